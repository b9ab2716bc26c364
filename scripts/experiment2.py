"""Experiment 2 of the study, headless: cued ESNs follow requested sequences, uncued do not.

    python scripts/experiment2.py --runs 10 --workers 2

Generates two tutor datasets from `--seed`: the cued one, whose tutor walls force a random
training sequence while the cue of the next loop is lit in the stem band, and the plain
alternation of experiment 1. Then, for seeds `--seed`, `--seed + 1`, ...: trains a cued
ESN (`--config`, default cued_physics) and tests it open loop; drives it alone for
`--closed-loop-steps` per requested sequence (`--sequences`, "random" drawing a fresh
sequence per run); and does the same with an uncued ESN (uncued_physics) given the same
requests (`--control-sequences`). Writes `results/experiment2.json`, `results/experiment2.md`
and `recordings/experiment2.rrd` (the best run: x and y over time for ABAB and a random
sequence, the cued and the uncued ESN side by side on AABB, the table).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def main() -> int:
    from robotmaze.experiments import experiment2

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--steps", type=int, default=50_000, help="tutor dataset length")
    parser.add_argument("--closed-loop-steps", type=int, default=7_000)
    parser.add_argument(
        "--sequences",
        nargs="+",
        default=list(experiment2.DEFAULT_SEQUENCES),
        help="requested sequences for the cued ESN (A/B or L/R letters, or 'random')",
    )
    parser.add_argument(
        "--control-sequences",
        nargs="*",
        default=list(experiment2.DEFAULT_CONTROL_SEQUENCES),
        help="requested sequences for the uncued control (none: skip the control)",
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--config", default=experiment2.CUED_CONFIG, help="cued ESN preset or TOML file"
    )
    parser.add_argument("--robot", help="robot name or MJCF path (default: reference)")
    parser.add_argument("--seed", type=int, default=0, help="data seed and first ESN seed")
    parser.add_argument("--out", type=Path, default=Path("results/experiment2.json"))
    parser.add_argument("--rrd", type=Path, default=Path("recordings/experiment2.rrd"))
    args = parser.parse_args()

    from joblib import Parallel, delayed
    from tqdm import tqdm

    from robotmaze.errors import UsageError
    from robotmaze.files import write_json, write_text
    from robotmaze.learning import dataset
    from robotmaze.reservoir import esn

    try:
        if args.runs < 1 or args.closed_loop_steps < 1 or args.workers < 1:
            raise UsageError("--runs, --closed-loop-steps and --workers must be >= 1")
        sequences = experiment2.check_sequences(args.sequences)
        controls = experiment2.check_sequences(args.control_sequences)
        config = esn.load_config(args.config)
        if config.n_inputs != 10:
            raise UsageError(f"--config {args.config} is not cued (it has {config.n_inputs} "
                             "inputs, not 10): use cued_physics or a cued TOML")  # fmt: skip
        if args.steps <= config.train_steps:
            raise UsageError(
                f"--steps {args.steps} leaves nothing to test after {config.train_steps} "
                "training steps: use more --steps"
            )
    except UsageError as error:
        print(f"experiment2: error: {error}", file=sys.stderr)
        return 2

    started = time.perf_counter()
    training = experiment2.training_sequence(args.seed)
    jobs = Parallel(n_jobs=min(args.workers, 2), return_as="list")(
        delayed(dataset.generate)(args.robot, sequence=sequence, steps=args.steps,
                                  seed=args.seed, progress=False)
        for sequence in (training, *(["RL"] if controls else []))
    )  # fmt: skip
    cued_data = jobs[0][0]
    uncued_data = jobs[1][0] if controls else None
    generated = time.perf_counter()

    seeds = [args.seed + i for i in range(args.runs)]
    runs_iter = Parallel(n_jobs=args.workers, return_as="generator_unordered")(
        delayed(experiment2.run_seed)(
            cued_data, uncued_data, seed, args.closed_loop_steps, sequences=sequences,
            control_sequences=controls, cued_config=config, robot=args.robot, keep=True,
        )
        for seed in seeds
    )  # fmt: skip
    runs = []
    for run in tqdm(runs_iter, total=len(seeds), desc="ESN runs", unit="run"):
        runs.append(run)  # Keep the rollouts of the best run so far only.
        best = max(runs, key=experiment2.score)
        for r in runs:
            if r is not best:
                r.trajectories = {}
    runs.sort(key=lambda r: r.seed)
    finished = time.perf_counter()
    results = experiment2.summarize(
        runs, config, cued_data, uncued_data,
        {"generate_s": generated - started, "runs_s": finished - generated,
         "workers": args.workers},
    )  # fmt: skip
    best = max(runs, key=experiment2.score)
    results["recorded_seed"] = best.seed
    write_json(args.out, results)
    write_text(args.out.with_suffix(".md"), experiment2.markdown_table(results))
    import robotmaze

    layout = robotmaze.load(args.robot).task.layout
    experiment2.write_recording(str(args.rrd), layout, best, results)
    ol = results["open_loop"]
    print(
        f"open loop over {len(runs)} runs: NRMSE {ol['nrmse']['mean']:.4f} "
        f"(var {ol['nrmse']['var']:.1e}), R2 {ol['r2']['mean']:.4f} (var {ol['r2']['var']:.1e})"
    )
    for name, row in results["sequences"].items():
        control = results["uncued_control"].get(name)
        print(
            f"{name:>18s}: cued accuracy {experiment2.format_accuracy(row['accuracy'])} "
            f"({row['followed_runs']} of {row['runs']} runs follow)"
            + (f"; uncued {experiment2.format_accuracy(control['accuracy'])}" if control else "")
        )
    print(f"{args.out}  {args.rrd}  ({finished - started:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
