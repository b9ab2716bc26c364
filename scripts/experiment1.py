"""Experiment 1 of the study, headless: tutor data, many ESNs, open- and closed-loop results.

    python scripts/experiment1.py --runs 50 --steps 50000 --closed-loop-steps 7000 --workers 2

Generates the tutor dataset (or reads `--data`), trains `--runs` ESNs with seeds
`--seed`, `--seed + 1`, ..., tests each open loop on the held-back steps and closed loop
(driving alone from where training ended), and writes `results/experiment1.json`,
`results/experiment1.md` and `recordings/experiment1.rrd` (best and worst run, the
open-loop prediction against the target, the table), and the reservoir analysis of the best
run (`robotmaze analyse`) in `results/experiment1_analysis/` and
`recordings/experiment1_analysis.rrd`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--steps", type=int, default=50_000, help="tutor dataset length")
    parser.add_argument("--closed-loop-steps", type=int, default=7_000)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--config", default="uncued_physics", help="ESN preset or TOML file (default: tuned)"
    )
    parser.add_argument("--robot", help="robot name or MJCF path (default: reference)")
    parser.add_argument("--seed", type=int, default=0, help="data seed and first ESN seed")
    parser.add_argument("--data", type=Path, help="use this dataset instead of generating one")
    parser.add_argument("--out", type=Path, default=Path("results/experiment1.json"))
    parser.add_argument("--rrd", type=Path, default=Path("recordings/experiment1.rrd"))
    parser.add_argument(
        "--analysis-steps",
        type=int,
        default=7_200,
        help="closed-loop steps for the reservoir analysis of the best run (0: skip it)",
    )
    args = parser.parse_args()

    from joblib import Parallel, delayed
    from tqdm import tqdm

    from robotmaze.errors import UsageError
    from robotmaze.experiments import experiment1
    from robotmaze.files import write_json, write_text
    from robotmaze.learning import dataset
    from robotmaze.reservoir import esn

    try:
        if args.runs < 1 or args.closed_loop_steps < 1 or args.workers < 1:
            raise UsageError("--runs, --closed-loop-steps and --workers must be >= 1")
        config = esn.load_config(args.config)
        started = time.perf_counter()
        if args.data:
            data = dataset.Dataset.load(args.data)
        else:
            data, _ = dataset.generate(args.robot, steps=args.steps, seed=args.seed)
        generated = time.perf_counter()
        if data.steps <= config.train_steps:
            raise UsageError(
                f"the dataset has {data.steps} steps; training takes {config.train_steps}, "
                "so nothing is left to test: use more --steps"
            )
    except UsageError as error:
        print(f"experiment1: error: {error}", file=sys.stderr)
        return 2

    seeds = [args.seed + i for i in range(args.runs)]
    jobs = Parallel(n_jobs=args.workers, return_as="generator_unordered")(
        delayed(experiment1.run_seed)(data, config, seed, args.closed_loop_steps,
                                      robot=args.robot, keep=True)
        for seed in seeds
    )  # fmt: skip
    runs = []
    for run in tqdm(jobs, total=len(seeds), desc="ESN runs", unit="run"):
        # Keep only what the recording needs: the best and the worst run so far.
        runs.append(run)
        ranked = sorted((r for r in runs if r.trajectory is not None), key=experiment1.score)
        for r in ranked[1:-1]:
            r.trajectory = r.predictions = None
    runs.sort(key=lambda r: r.seed)
    finished = time.perf_counter()
    results = experiment1.summarize(
        runs, config, data,
        {"generate_s": generated - started, "runs_s": finished - generated,
         "workers": args.workers},
    )  # fmt: skip
    ranked = sorted(runs, key=experiment1.score)
    if args.analysis_steps > 0:
        results["analysis"] = _analyse_best(data, config, ranked[-1].seed, args)
    write_json(args.out, results)
    write_text(args.out.with_suffix(".md"), experiment1.markdown_table(results))
    import robotmaze

    layout = robotmaze.load(args.robot).task.layout
    experiment1.write_recording(str(args.rrd), layout, ranked[-1], ranked[0], data, results)
    ol, cl = results["open_loop"], results["closed_loop"]
    print(
        f"open loop over {len(runs)} runs: NRMSE {ol['nrmse']['mean']:.4f} "
        f"(var {ol['nrmse']['var']:.1e}), R2 {ol['r2']['mean']:.4f} (var {ol['r2']['var']:.1e})\n"
        f"closed loop: {cl['alternating_runs']} of {cl['runs']} runs alternate for "
        f"{args.closed_loop_steps} steps\n{args.out}  {args.rrd}  "
        f"({finished - started:.0f} s)"
    )
    return 0


def _analyse_best(data, config, seed: int, args: argparse.Namespace) -> dict:
    """PCA and decoding (`robotmaze analyse`) of the best run's ESN, retrained from its seed."""
    import tempfile

    from robotmaze.analysis import reservoir_analysis as analysis
    from robotmaze.learning import training

    model, result = training.train(data, config, seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "best.npz"
        model.save(path, extra=result["extra"])
        found = analysis.analyse(
            path,
            steps=args.analysis_steps,
            rrd=args.rrd.with_name("experiment1_analysis.rrd"),
            out=args.out.parent / "experiment1_analysis" / "analysis.json",
            figures_dir=args.out.parent / "experiment1_analysis",
            robot=args.robot,
        )
    return {"seed": seed, "pca": found["pca"], "decoding": found["decoding"]}


if __name__ == "__main__":
    sys.exit(main())
