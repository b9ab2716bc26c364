"""Robustness: does the alternation survive another body, and does retraining restore it?

    python scripts/robustness.py [--robots models/robots/*.xml] [--perturb SPEC ...]
                                 [--sweep sensor_noise=0,0.01,0.02,0.04,0.08] [--runs 2]

Conditions: every robot file in `--robots` unperturbed, every `--perturb` spec on the
reference robot, and every value of the `--sweep` axis on the reference robot. For each:

- tutor: does the tutor itself (with tutor walls, on this body) alternate without collision?
- transfer: ESNs trained on the reference robot's tutor data drive this body;
- retrain: ESNs trained on this body's own tutor data drive it.

The same for cued ESNs (`--cued-config`, experiment 2): trained on the reference robot's
cued data (transfer) or on this body's (retrain), asked for `--cued-sequence` (AABB).

Metrics per condition: tutor success, open-loop NRMSE of the retrained ESNs, closed-loop
alternating runs (transfer and retrain), collisions, and the cued ESNs' sequence accuracy
(transfer and retrain). Writes `results/robustness.json` (a list of conditions),
`results/robustness.md`, a sweep figure `results/robustness_sweep.png`, and
`recordings/robustness.rrd` with one entity subtree per condition (the first run's rollouts).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np


def _conditions(args: argparse.Namespace) -> list[dict]:
    conditions = [{"name": Path(r).stem, "robot": r, "perturb": None} for r in args.robots]
    for spec in args.perturb:
        conditions.append({"name": f"reference {spec}", "robot": None, "perturb": spec})
    if args.sweep:
        axis, _, values = args.sweep.partition("=")
        for value in values.split(","):
            conditions.append(
                {"name": f"{axis}={value}", "robot": None, "perturb": f"{axis}={value}",
                 "sweep": (axis, float(value))}
            )  # fmt: skip
    return conditions


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    root = Path(__file__).resolve().parent.parent
    parser.add_argument("--robots", nargs="*", default=sorted(
        str(p) for p in (root / "models" / "robots").glob("*.xml")))  # fmt: skip
    parser.add_argument("--perturb", nargs="*", default=["friction=0.5", "wheel_gain=0.9"])
    parser.add_argument("--sweep", default="sensor_noise=0,0.01,0.02,0.04,0.08")
    parser.add_argument("--runs", type=int, default=2, help="ESN seeds per condition")
    parser.add_argument("--steps", type=int, default=50_000, help="tutor dataset length")
    parser.add_argument("--closed-loop-steps", type=int, default=4_000)
    parser.add_argument("--config", default="uncued_physics")
    parser.add_argument("--cued-config", default="cued_physics")
    parser.add_argument(
        "--cued-sequence", default="AABB", help="what the cued ESNs are asked for ('' : skip)"
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=Path("results/robustness.json"))
    parser.add_argument("--rrd", type=Path, default=Path("recordings/robustness.rrd"))
    args = parser.parse_args()

    from joblib import Parallel, delayed
    from tqdm import tqdm

    from robotmaze.errors import UsageError
    from robotmaze.files import write_json, write_text
    from robotmaze.reservoir import esn
    from robotmaze.world import robot

    try:
        for path in args.robots:
            robot.check_robot(path)
        config = esn.load_config(args.config)
        cued_config = esn.load_config(args.cued_config) if args.cued_sequence else None
        if args.cued_sequence:
            from robotmaze.world.itinerary import parse_sequence

            parse_sequence(args.cued_sequence)
        conditions = _conditions(args)
        from robotmaze.world import variations

        for condition in conditions:
            variations.parse(condition["perturb"])
    except UsageError as error:
        print(f"robustness: error: {error}", file=sys.stderr)
        return 2

    import tempfile

    from robotmaze.experiments import experiment2
    from robotmaze.learning import dataset

    started = time.perf_counter()
    seeds = list(range(args.runs))
    training_sequence = experiment2.training_sequence(0)
    kinds = {"uncued": ("RL", config)}
    if cued_config is not None:
        kinds["cued"] = (training_sequence, cued_config)
    reference = dict(zip(kinds, Parallel(n_jobs=min(args.workers, len(kinds)))(
        delayed(dataset.generate)(None, sequence=sequence, steps=args.steps, seed=0,
                                  progress=False)
        for sequence, _ in kinds.values()), strict=True))  # fmt: skip
    reference = {kind: data for kind, (data, _) in reference.items()}
    with tempfile.TemporaryDirectory() as tmp:
        # The transfer ESNs are trained once, on the reference robot, and shared as files.
        trained = list(tqdm(
            Parallel(n_jobs=args.workers, return_as="generator")(
                delayed(_train_reference)(reference[kind], kinds[kind][1], seed, Path(tmp), kind)
                for kind in kinds for seed in seeds),
            total=len(seeds) * len(kinds), desc="reference ESNs", unit="ESN"))  # fmt: skip
        models = {kind: [(s, p) for k, s, p in trained if k == kind] for kind in kinds}
        jobs = Parallel(n_jobs=args.workers, return_as="generator")(
            delayed(_condition)(c, config, cued_config, models, reference, args.steps,
                                args.closed_loop_steps, args.cued_sequence, training_sequence)
            for c in conditions
        )  # fmt: skip
        results = list(tqdm(jobs, total=len(conditions), desc="conditions", unit="condition"))
    report = {"conditions": [r["metrics"] for r in results], "config": config.to_dict(),
              "seeds": seeds, "seconds": time.perf_counter() - started}  # fmt: skip
    write_json(args.out, report)
    write_text(args.out.with_suffix(".md"), _markdown(report))
    _figure(report, args.out.with_name("robustness_sweep.png"))
    _recording(results, args.rrd)
    print(_markdown(report))
    return 0


def _train_reference(data, config, seed: int, folder: Path, kind: str) -> tuple[str, int, Path]:
    """An ESN trained on the reference robot's data, saved for the transfer runs."""
    from robotmaze.learning import training

    model, result = training.train(data, config, seed)
    path = folder / f"reference_{kind}_{seed}.npz"
    model.save(path, extra=result["extra"])
    return kind, seed, path


def _cued(condition: dict, cued_config, models, reference_data, steps: int, cl_steps: int,
          sequence: str, training_sequence: str) -> dict:  # fmt: skip
    """The cued ESNs on this body: transfer and retrain, asked for `sequence`."""
    from robotmaze.experiments import experiment1
    from robotmaze.learning import dataset, training
    from robotmaze.reservoir.esn import Esn

    robot, perturb = condition["robot"], condition["perturb"]
    if robot is None and perturb is None:
        own_data = reference_data
    else:
        own_data, _ = dataset.generate(robot, sequence=training_sequence, steps=steps, seed=0,
                                       perturb=perturb, progress=False)  # fmt: skip
    found: dict = {"transfer": [], "retrain": []}
    follows: dict = {"transfer": [], "retrain": []}
    collisions: dict = {"transfer": [], "retrain": []}
    decisions: dict = {"transfer": [], "retrain": []}
    for seed, path in models:
        model = Esn.load(path)
        start = model.metadata["extra"]["closed_loop_start"]
        for kind in ("transfer", "retrain"):
            if kind == "retrain":
                model, result = training.train(own_data, cued_config, seed)
                start = result["extra"]["closed_loop_start"]
            summary, _ = experiment1.drive(
                model, start, cl_steps, robot=robot, perturb=perturb, seed=seed,
                sequence=sequence,
            )  # fmt: skip
            found[kind].append(summary["sequence_accuracy"])
            collisions[kind].append(summary["collisions"])
            decisions[kind].append(summary["decisions_taken"])
            follows[kind].append(
                summary["sequence_accuracy"] == 1.0
                and summary["collisions"] == 0
                and summary["off_course"] == 0
            )
    mean = {k: float(np.mean([a or 0.0 for a in v])) for k, v in found.items()}
    return {
        "sequence": sequence,
        **mean,
        "per_run": found,
        "followed_runs": {k: sum(v) for k, v in follows.items()},
        "collisions": collisions,
        "decisions": decisions,
    }


def _condition(
    condition: dict, config, cued_config, models: dict, reference: dict, steps: int,
    cl_steps: int, cued_sequence: str, training_sequence: str,
) -> dict:  # fmt: skip
    """Tutor check, transfer and retrain for one condition (runs in a worker)."""
    import robotmaze
    from robotmaze.control import rollout
    from robotmaze.control.tutor import BraitenbergTutor
    from robotmaze.experiments import experiment1
    from robotmaze.learning import dataset, training
    from robotmaze.reservoir.esn import Esn
    from robotmaze.world.task import CONTROL_TIMESTEP_S

    robot, perturb = condition["robot"], condition["perturb"]
    env = robotmaze.load(robot, tutor_walls=True, time_limit=float("inf"), perturb=perturb)
    tutor = BraitenbergTutor(env.task.robot, CONTROL_TIMESTEP_S)
    tutor_log = rollout.run(env, tutor, cl_steps, progress=False)
    tutor_summary = rollout.summarize(env, tutor_log)
    tutor_ok = tutor_summary["alternation_accuracy"] == 1.0 and tutor_summary["collisions"] == 0

    if robot is None and perturb is None:
        own_data = reference["uncued"]
    else:
        own_data, _ = dataset.generate(robot, steps=steps, seed=0, perturb=perturb,
                                       progress=False)  # fmt: skip
    transfer, retrain, nrmse, logs = [], [], [], {}
    for seed, path in models["uncued"]:
        model = Esn.load(path)
        summary, log = experiment1.drive(
            model, model.metadata["extra"]["closed_loop_start"], cl_steps,
            robot=robot, perturb=perturb, seed=seed,
        )  # fmt: skip
        transfer.append(summary)
        logs.setdefault("transfer", log)
        model, result = training.train(own_data, config, seed)
        nrmse.append(result["metrics"]["nrmse"])
        summary, log = experiment1.drive(
            model, result["extra"]["closed_loop_start"], cl_steps,
            robot=robot, perturb=perturb, seed=seed,
        )  # fmt: skip
        retrain.append(summary)
        logs.setdefault("retrain", log)
    metrics = {
        "condition": condition["name"],
        "robot": robot or "reference",
        "perturb": perturb,
        "sweep": condition.get("sweep"),
        "tutor_alternates": bool(tutor_ok),
        "tutor_collisions": tutor_summary["collisions"],
        "tutor_data_collisions": own_data.metadata["collisions"],
        "open_loop_nrmse_retrained": float(np.mean(nrmse)),
        "transfer_alternating_runs": sum(s["alternates"] for s in transfer),
        "retrain_alternating_runs": sum(s["alternates"] for s in retrain),
        "transfer_collisions": [s["collisions"] for s in transfer],
        "retrain_collisions": [s["collisions"] for s in retrain],
        "transfer_decisions": [s["decisions"] for s in transfer],
        "retrain_decisions": [s["decisions"] for s in retrain],
        "runs": len(models["uncued"]),
        "closed_loop_steps": cl_steps,
        "cued_sequence_accuracy": None
        if cued_config is None
        else _cued(condition, cued_config, models["cued"], reference["cued"], steps, cl_steps,
                   cued_sequence, training_sequence),
    }  # fmt: skip
    return {"metrics": metrics, "logs": logs, "layout": env.task.layout}


def _markdown(report: dict) -> str:
    rows = ["| condition | tutor alternates | NRMSE (retrained) | transfer alternating | "
            "retrain alternating | collisions (transfer / retrain) | cued accuracy "
            "(transfer / retrain) | cued runs following (transfer / retrain) |",
            "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for c in report["conditions"]:
        cued = c["cued_sequence_accuracy"]
        rows.append(
            f"| {c['condition']} | {'yes' if c['tutor_alternates'] else 'no'} | "
            f"{c['open_loop_nrmse_retrained']:.4f} | "
            f"{c['transfer_alternating_runs']}/{c['runs']} | "
            f"{c['retrain_alternating_runs']}/{c['runs']} | "
            f"{sum(c['transfer_collisions'])} / {sum(c['retrain_collisions'])} | "
            + (f"{cued['transfer']:.2f} / {cued['retrain']:.2f} ({cued['sequence']}) | "
               f"{cued['followed_runs']['transfer']}/{c['runs']} / "
               f"{cued['followed_runs']['retrain']}/{c['runs']} |"
               if cued else "- | - |")
        )  # fmt: skip
    return (
        "# Robustness\n\n"
        + "\n".join(rows)
        + (
            f"\n\n{report['conditions'][0]['closed_loop_steps']} closed-loop steps per run; "
            "a run alternates with no repeated decision, no collision and no off-course move. "
            "Cued accuracy: the fraction of the cued ESNs' decisions that took the requested "
            "loop (mean over runs); a cued run follows when every decision does, with no "
            "collision and no off-course move.\n"
        )
    )


def _figure(report: dict, path: Path) -> None:
    """The sweep: fraction of runs alternating (uncued) and following (cued) per value."""
    sweep = [c for c in report["conditions"] if c["sweep"]]
    if not sweep:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robotmaze.files import atomic_path

    axis = sweep[0]["sweep"][0]
    x = [c["sweep"][1] for c in sweep]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for kind in ("transfer", "retrain"):
        ax.plot(x, [c[f"{kind}_alternating_runs"] / c["runs"] for c in sweep], "o-",
                label=f"uncued ESN alternates ({kind})")  # fmt: skip
    for kind, marker in (("transfer", "s:"), ("retrain", "^:")):
        if sweep[0]["cued_sequence_accuracy"]:
            followed = [c["cued_sequence_accuracy"]["followed_runs"][kind] for c in sweep]
            ax.plot(x, [f / c["runs"] for f, c in zip(followed, sweep, strict=True)], marker,
                    label=f"cued ESN follows AABB ({kind})")  # fmt: skip
    ax.plot(x, [float(c["tutor_alternates"]) for c in sweep], "k--", label="tutor alternates")
    ax.set_xlabel(axis)
    ax.set_ylabel("fraction of runs that succeed")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def _recording(results: list[dict], path: Path) -> None:
    from robotmaze.recording import rollout_log as recording

    views, parts = [], []
    for i, result in enumerate(results):
        for kind, log in result["logs"].items():
            prefix = f"conditions/c{i}/{kind}"
            name = f"{result['metrics']['condition']}: {kind}"
            views.append(recording.rollout_view(prefix, maze_size=result["layout"].size,
                                                name=name))  # fmt: skip
            parts.append((prefix, log, result["layout"], name))
    with recording.recording_file(
        path, recording.blueprint(*views), recording_name="robustness"
    ) as rec:
        for prefix, log, layout, name in parts:
            recording.log_rollout(rec, layout, log, prefix=prefix, description=f"# {name}")


if __name__ == "__main__":
    sys.exit(main())
