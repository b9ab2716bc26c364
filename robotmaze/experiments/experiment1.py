"""Experiment 1: ESNs trained on the tutor's data alternate on their own (or do not).

For each seed: build an ESN, fit it on the first `train_steps` of the tutor dataset,
test it open loop on the rest (NRMSE, R2), then let it drive the robot alone, without
tutor walls, from where training ended with the reservoir state carried over, for
`closed_loop_steps`. A run *alternates* when it makes no repeated decision, no
collision and no off-course move. Runs are independent and go to worker processes.

`scripts/experiment1.py` is the command line; `results/experiment1.json` keeps the keys
listed in `summarize` so results compare across versions.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from robotmaze.control import rollout
from robotmaze.learning.dataset import Dataset
from robotmaze.reservoir import esn
from robotmaze.world.trajectory import Trajectory


@dataclasses.dataclass
class RunResult:
    """One seed's open-loop scores, closed-loop summary and (optionally) its rollout."""

    seed: int
    open_loop: dict[str, float]
    closed_loop: dict[str, Any]
    timings: dict[str, float]
    trajectory: Trajectory | None = None
    predictions: np.ndarray | None = None


def drive(
    model: esn.Esn,
    start: Sequence[float],
    steps: int,
    *,
    robot: str | None = None,
    perturb: str | None = None,
    seed: int = 0,
    sequence: str = "RL",
) -> tuple[dict[str, Any], Trajectory]:
    """Lets a trained ESN drive alone (no tutor walls) from `start`; returns the summary
    (with "alternates": no failure at all) and the rollout. The ESN's state moves on.

    `sequence` is the requested loops: a cued ESN sees them as cues, and the summary's
    `requested` and `sequence_accuracy` score every ESN against them.
    """
    import robotmaze
    from robotmaze.control.esn_policy import EsnPolicy
    from robotmaze.world.task import CONTROL_TIMESTEP_S

    env = robotmaze.load(
        robot, seed=seed, time_limit=float("inf"), start=tuple(start),
        cues=model.config.n_inputs == 10, perturb=perturb, sequence=sequence,
    )  # fmt: skip
    policy = EsnPolicy(model, env.task.robot, CONTROL_TIMESTEP_S)
    log = rollout.run(env, policy, steps, progress=False)
    log.series["esn/heading"] = log.heading_command.copy()
    summary = rollout.summarize(env, log, seed=seed)
    summary["alternates"] = summary["first_failure_step"] is None
    return summary, log


def run_seed(
    data: Dataset,
    config: esn.EsnConfig,
    seed: int,
    closed_loop_steps: int,
    *,
    robot: str | None = None,
    perturb: str | None = None,
    keep: bool = False,
) -> RunResult:
    """Trains one ESN and drives with it. With `keep`, the rollout and predictions stay."""
    return train_and_drive(
        data, config, seed, closed_loop_steps, robot=robot, perturb=perturb, keep=keep
    )[2]


def train_and_drive(
    data: Dataset,
    config: esn.EsnConfig,
    seed: int,
    closed_loop_steps: int,
    *,
    robot: str | None = None,
    perturb: str | None = None,
    keep: bool = False,
) -> tuple[esn.Esn, list[float], RunResult]:
    """`run_seed`, also returning the ESN, put back where its closed loop started (state
    and noise), and that start pose, so that it can drive again (e.g. other requests)."""
    from robotmaze.learning.training import train

    started = time.perf_counter()
    model, result = train(data, config, seed)
    trained = time.perf_counter()
    start = result["extra"]["closed_loop_start"]
    checkpoint = model.checkpoint()
    summary, log = drive(model, start, closed_loop_steps, robot=robot, perturb=perturb, seed=seed)
    model.restore(checkpoint)
    run = RunResult(
        seed=seed,
        open_loop=result["metrics"],
        closed_loop=summary,
        timings={
            "fit_s": result["timings"]["fit_seconds"],
            "open_loop_s": result["timings"]["run_seconds"],
            "closed_loop_s": time.perf_counter() - trained,
            "total_s": time.perf_counter() - started,
        },
        trajectory=log if keep else None,
        predictions=result["predictions"] if keep else None,
    )
    return model, start, run


def _mean_var(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=float)
    return {"mean": float(array.mean()), "var": float(array.var())}


def summarize(
    runs: Sequence[RunResult], config: esn.EsnConfig, data: Dataset, timings: dict[str, float]
) -> dict[str, Any]:
    """The results JSON: open-loop table, closed-loop counts, config, seeds, timings."""
    closed = [r.closed_loop for r in runs]
    return {
        "open_loop": {
            "nrmse": _mean_var([r.open_loop["nrmse"] for r in runs]),
            "nrmse_std": _mean_var([r.open_loop["nrmse_std"] for r in runs]),
            "r2": _mean_var([r.open_loop["r2"] for r in runs]),
            "paper": {
                "nrmse": {"mean": 0.0171, "var": 5.4466e-06},
                "r2": {"mean": 0.9962, "var": 1.0192e-06},
            },
        },
        "closed_loop": {
            "runs": len(runs),
            "alternating_runs": sum(c["alternates"] for c in closed),
            "decisions": [c["decisions"] for c in closed],
            "first_failure_step": [c["first_failure_step"] for c in closed],
            "first_failure_kind": [c["first_failure_kind"] for c in closed],
            "collisions": [c["collisions"] for c in closed],
            "alternation_accuracy": [c["alternation_accuracy"] for c in closed],
            "steps": closed[0]["steps"] if closed else 0,
        },
        "config": config.to_dict(),
        "seeds": [r.seed for r in runs],
        "data": data.metadata,
        "timings": {
            **timings,
            "per_run_mean_s": {
                key: float(np.mean([r.timings[key] for r in runs])) for key in runs[0].timings
            },
        },
    }


def score(run: RunResult) -> tuple:
    """Orders runs from worst to best: survival, then decisions, then NRMSE."""
    failure = run.closed_loop["first_failure_step"]
    survived = run.closed_loop["steps"] if failure is None else failure
    return (survived, len(run.closed_loop["decisions"]), -run.open_loop["nrmse"])


def markdown_table(results: dict[str, Any]) -> str:
    """The open-loop table beside the paper's, and the closed-loop count."""
    ol, cl = results["open_loop"], results["closed_loop"]
    rows = [
        "| | NRMSE (range) | NRMSE (std) | R2 |",
        "|---|---|---|---|",
        f"| ours, mean over {cl['runs']} runs | {ol['nrmse']['mean']:.4f} | "
        f"{ol['nrmse_std']['mean']:.4f} | {ol['r2']['mean']:.4f} |",
        f"| ours, variance | {ol['nrmse']['var']:.2e} | {ol['nrmse_std']['var']:.2e} | "
        f"{ol['r2']['var']:.2e} |",
        "| paper, mean over 50 runs | 0.0171 | - | 0.9962 |",
        "| paper, variance | 5.4e-06 | - | 1.0e-06 |",
    ]
    return (
        "# Experiment 1: open loop\n\n" + "\n".join(rows) + "\n\n# Closed loop\n\n"
        f"{cl['alternating_runs']} of {cl['runs']} runs alternate for {cl['steps']} steps "
        "with no collision, no repeated decision and no off-course move.\n\n"
        "| seed | decisions | first failure | collisions |\n|---|---|---|---|\n"
        + "\n".join(
            f"| {seed} | {d or '-'} | {f'{k} at step {f}' if f is not None else 'none'} | {c} |"
            for seed, d, f, k, c in zip(
                results["seeds"],
                cl["decisions"],
                cl["first_failure_step"],
                cl["first_failure_kind"],
                cl["collisions"],
                strict=True,
            )
        )
        + "\n\nConfig: `"
        + str(results["config"])
        + "`\n"
    )


def write_recording(
    path: str,
    layout: Any,
    best: RunResult,
    worst: RunResult,
    data: Dataset,
    results: dict[str, Any],
) -> None:
    """`recordings/experiment1.rrd`: the best and worst closed loops, the open-loop
    prediction against the target, and the table, each in its own tab."""
    import rerun as rr
    import rerun.blueprint as rrb

    from robotmaze.recording import rollout_log as recording

    train_steps = results["config"]["train_steps"]
    views = [
        recording.rollout_view("best", maze_size=layout.size, name=f"best run (seed {best.seed})"),
        recording.rollout_view(
            "worst", maze_size=layout.size, name=f"worst run (seed {worst.seed})"
        ),
        rrb.TimeSeriesView(name="open loop (best run)", origin="/open_loop"),
        rrb.TextDocumentView(name="results", origin="/results"),
    ]
    with recording.recording_file(
        path, recording.blueprint(*views), recording_name="experiment 1"
    ) as rec:
        for prefix, run in (("best", best), ("worst", worst)):
            summary = run.closed_loop
            recording.log_rollout(
                rec, layout, run.trajectory, prefix=prefix,
                description=f"# {prefix} run: seed {run.seed}\n\nESN alone, no tutor walls, "
                f"{summary['steps']} steps. Decisions `{summary['decisions'] or '-'}`, "
                f"collisions {summary['collisions']}, first failure step "
                f"{summary['first_failure_step']}.",
            )  # fmt: skip
        steps = np.arange(train_steps, data.steps)
        time = [rr.TimeColumn(recording.TIMELINE, sequence=steps)]
        for name, values in (("target", data.target[train_steps:]),
                             ("prediction", best.predictions)):  # fmt: skip
            rec.log(f"open_loop/{name}", rr.SeriesLines(names=name), static=True)
            rec.send_columns(f"open_loop/{name}", time, rr.Scalars.columns(scalars=values))
        rec.log(
            "results",
            rr.TextDocument(markdown_table(results), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
