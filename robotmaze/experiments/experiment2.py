"""Experiment 2: with cues the rule becomes explicit, and a cued ESN follows any sequence.

The tutor walls force a random training sequence of loops (repeats and alternations alike,
so the cue, not the history, predicts the next loop) while the cue of the loop about to be
taken is lit in the stem band. For each seed a cued ESN is trained on those data and an
uncued one on the plain alternation (experiment 1); both then drive alone from where
training ended while the task lights the cue for the next letter of each requested
sequence. The cued ESN should follow every sequence, also random ones it never saw; the
uncued one, blind to the cues, keeps alternating (the negative control).

The experiment (`engine`'s protocol): `Options`, `run`, `summarize` (the results JSON,
whose keys stay fixed: `open_loop.*`, `sequences.{SEQ}.accuracy`,
`uncued_control.{SEQ}.accuracy`), `markdown` and `write_recording`
(`experiment2_recording`). `drive_seeds` runs the seeds on datasets in memory: the study
composes it too.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from robotmaze.control import loop_time
from robotmaze.errors import UsageError
from robotmaze.experiments import jobs, paper
from robotmaze.experiments.closed_loop import (
    check_sequences,
    drives,
    follow,
    training_sequence,
)
from robotmaze.experiments.engine import Outcome, completed
from robotmaze.experiments.experiment2_recording import write_recording
from robotmaze.experiments.inputs import cued_config, generate_datasets
from robotmaze.experiments.jobs import best_and_worst_kept
from robotmaze.experiments.report_text import format_value, run_length
from robotmaze.experiments.run_statistics import mean_of_scored, mean_timings, mean_var
from robotmaze.learning.dataset import Dataset
from robotmaze.learning.progress import OnSteps
from robotmaze.learning.training import train
from robotmaze.reservoir import targets
from robotmaze.reservoir.config import PAPER_UNCUED_PRESET, EsnConfig, load_config
from robotmaze.world.itinerary import RANDOM
from robotmaze.world.trajectory import Trajectory

__all__ = ["Options", "RunResult", "drive_seeds", "markdown", "run", "summarize", "write_recording"]

DEFAULT_SEQUENCES = (*paper.SEQUENCES, RANDOM)
DEFAULT_CONTROL_SEQUENCES = ("AABB", RANDOM)
CUED_CONFIG = "cued_physics"
# The uncued control's ESN: the paper's training (it cannot see the cues whatever its
# training; `results/experiment2.json` was measured with it). The study's control is driven
# by experiment 1's ESNs instead.
UNCUED_CONFIG = PAPER_UNCUED_PRESET
OPEN_LOOP_KEYS = ("nrmse", "nrmse_std", "r2", "heading_rmse_rad")
DEFAULT_RUNS = 10


@dataclasses.dataclass(frozen=True)
class RunResult:
    """One seed: the cued ESN's open-loop scores and, per requested sequence, the closed-loop
    summaries of the cued ESN and of the uncued control (and, with `keep`, the rollouts)."""

    seed: int
    open_loop: dict[str, float]
    cued: dict[str, dict[str, Any]]
    uncued: dict[str, dict[str, Any]]
    timings: dict[str, float]
    trajectories: dict[str, Trajectory] = dataclasses.field(default_factory=dict)

    def without_rollouts(self) -> RunResult:
        """This run without what only a recording needs (the rollouts)."""
        return dataclasses.replace(self, trajectories={})


def run_seed(
    cued_data: Dataset,
    uncued_data: Dataset | None,
    seed: int,
    steps: int,
    *,
    sequences: Sequence[str] = DEFAULT_SEQUENCES,
    control_sequences: Sequence[str] = DEFAULT_CONTROL_SEQUENCES,
    cued_config: EsnConfig | None = None,
    uncued_config: EsnConfig | None = None,
    robot: str | None = None,
    perturb: str | None = None,
    keep: bool = False,
    on_steps: OnSteps | None = None,
    loops: int | None = None,
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS,
) -> RunResult:
    """Trains the cued ESN (and, given `uncued_data`, the uncued control) with `seed` and
    lets each drive `steps` steps per requested sequence; `on_steps` is told the reservoir
    and closed-loop steps as they are done (`run_steps` of them). With `loops`, each ESN's
    closed loops are as long as `loop_time.run_length` says at the pace of its own dataset,
    and a sequence is followed when its first `loops` decisions are
    (`closed_loop.follows_in_loops`)."""
    started = time.perf_counter()
    config = cued_config or load_config(CUED_CONFIG)
    model, result = train(cued_data, config, seed, on_steps=on_steps)
    options = {"robot": robot, "perturb": perturb, "keep": keep, "on_steps": on_steps}
    judged = {"loops": loop_time.DEFAULT_LOOPS if loops is None else loops}
    start = result["extra"]["closed_loop_start"]
    length, pace = loop_time.run_length(
        cued_data.decision_steps, steps, loops, max_closed_loop_steps
    )
    cued, trajectories = follow(
        model, start, sequences, seed, length, prefix="cued", pace=pace, **judged, **options
    )
    cued_done = time.perf_counter()
    uncued: dict[str, dict[str, Any]] = {}
    if uncued_data is not None and control_sequences:
        control, control_result = train(
            uncued_data, uncued_config or load_config(UNCUED_CONFIG), seed, on_steps=on_steps
        )
        start = control_result["extra"]["closed_loop_start"]
        length, pace = loop_time.run_length(
            uncued_data.decision_steps, steps, loops, max_closed_loop_steps
        )
        uncued, more = follow(
            control,
            start,
            control_sequences,
            seed,
            length,
            prefix="uncued",
            pace=pace,
            **judged,
            **options,
        )
        trajectories.update(more)
    return RunResult(
        seed=seed,
        open_loop=result["metrics"],
        cued=cued,
        uncued=uncued,
        timings={
            "fit_s": result["timings"]["fit_seconds"],
            "cued_s": cued_done - started,
            "uncued_s": time.perf_counter() - cued_done,
            "total_s": time.perf_counter() - started,
        },
        trajectories=trajectories,
    )


def run_steps(
    cued_data: Dataset,
    uncued_data: Dataset | None,
    steps: int,
    sequences: Sequence[str],
    control_sequences: Sequence[str],
    loops: int | None = None,
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS,
) -> int:
    """The steps `run_seed` counts: each dataset's reservoir steps, a closed loop per
    requested sequence of the cued ESN, and the uncued control's one (`closed_loop.drives`),
    each as long as `loop_time.run_length` says."""

    def length(data: Dataset) -> int:
        return loop_time.run_length(data.decision_steps, steps, loops, max_closed_loop_steps)[0]

    total = cued_data.steps + length(cued_data) * drives(True, sequences)
    if uncued_data is not None and control_sequences:
        total += uncued_data.steps + length(uncued_data) * drives(False, control_sequences)
    return total


def drive_seeds(
    cued_data: Dataset,
    uncued_data: Dataset | None,
    *,
    runs: int,
    closed_loop_steps: int,
    seed: int = 0,
    workers: int = 1,
    scheduler: str | None = None,
    sequences: Sequence[str] = DEFAULT_SEQUENCES,
    control_sequences: Sequence[str] = DEFAULT_CONTROL_SEQUENCES,
    config: EsnConfig | None = None,
    robot: str | None = None,
    progress: bool = True,
    description: str = "ESN runs",
    loops: int | None = None,
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS,
) -> list[RunResult]:
    """`run_seed` for seeds `seed`, `seed + 1`, ... in worker processes (or on the Dask
    cluster at `scheduler`), in seed order; with `loops`, judged in loops (`run_seed`).

    Only the best run (`score`) keeps its rollouts, for the recording.

    Raises:
      FailedRunsError: naming the seeds that raised, with the other runs' results.
    """
    job = functools.partial(
        run_seed,
        cued_data,
        uncued_data,
        steps=closed_loop_steps,
        sequences=sequences,
        control_sequences=control_sequences,
        cued_config=config,
        robot=robot,
        keep=True,
        loops=loops,
        max_closed_loop_steps=max_closed_loop_steps,
    )
    seeds = range(seed, seed + runs)
    return jobs.run_seeds(
        job,
        seeds,
        workers=workers,
        scheduler=scheduler,
        description=description,
        progress=progress,
        keep=_best_kept,
        steps=run_steps(
            cued_data,
            uncued_data,
            closed_loop_steps,
            sequences,
            control_sequences,
            loops,
            max_closed_loop_steps,
        ),
    )


def _best_kept(results: list[RunResult]) -> list[RunResult]:
    return best_and_worst_kept(results, score, RunResult.without_rollouts)


def score(run: RunResult) -> tuple:
    """Orders runs from worst to best: sequences followed, mean accuracy, then NRMSE."""
    accuracies = [s["sequence_accuracy"] or 0.0 for s in run.cued.values()]
    followed = sum(s["follows"] for s in run.cued.values())
    return (followed, float(np.mean(accuracies)), -run.open_loop["nrmse"])


def best(results: Sequence[RunResult]) -> RunResult:
    """The best run by `score`."""
    return max(results, key=score)


def sequence_table(per_run: Sequence[dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """name -> accuracy (mean over runs) and the per-run facts behind it."""
    table = {}
    for name in per_run[0] if per_run else ():
        summaries = [run[name] for run in per_run]
        accuracies = [s["sequence_accuracy"] for s in summaries]
        table[name] = {
            "accuracy": mean_of_scored(accuracies),
            "accuracy_per_run": accuracies,
            "followed_runs": sum(s["follows"] for s in summaries),
            "runs": len(summaries),
            "decisions_per_run": [len(s["decisions_taken"]) for s in summaries],
            "requested": [s["requested"] for s in summaries],
            "decisions": [s["decisions_taken"] for s in summaries],
            "collisions": [s["collisions"] for s in summaries],
            "off_course": [s["off_course"] for s in summaries],
            "alternation_accuracy": [s["alternation_accuracy"] for s in summaries],
        }
    return table


def summarize(outcome: Outcome[RunResult]) -> dict[str, Any]:
    """The results JSON of `run`: `measured`, and which seed the recording shows."""
    found = outcome.extra
    results = measured(
        outcome.runs, found["config"], found["cued_data"], found["uncued_data"], outcome.timings
    )
    results["recorded_seed"] = best(outcome.runs).seed
    return results


def measured(
    runs: Sequence[RunResult],
    config: EsnConfig,
    cued_data: Dataset,
    uncued_data: Dataset | None,
    timings: dict[str, float],
) -> dict[str, Any]:
    """The cued open-loop table, the sequence accuracies and the control of the runs."""
    return {
        "open_loop": {
            **{key: mean_var(r.open_loop[key] for r in runs) for key in OPEN_LOOP_KEYS},
            "measured_on": targets.MEASURED_ON[config.target],
            "paper": paper.CUED_OPEN_LOOP.to_dict(),
        },
        "sequences": sequence_table([r.cued for r in runs]),
        "uncued_control": sequence_table([r.uncued for r in runs]),
        "steps": runs[0].cued[next(iter(runs[0].cued))]["steps"] if runs else 0,
        "loops": _loops_asked(runs),
        "training_sequence": cued_data.metadata["sequence"],
        "config": config.to_dict(),
        "seeds": [r.seed for r in runs],
        "data": {
            "cued": cued_data.metadata,
            "uncued": uncued_data.metadata if uncued_data is not None else None,
        },
        "timings": {**timings, "per_run_mean_s": mean_timings(runs)},
    }


def _loops_asked(runs: Sequence[RunResult]) -> int | None:
    """The loops the closed loops were judged in (None: judged in steps)."""
    first = next((s for r in runs for s in r.cued.values()), None)
    return (
        None
        if first is None or "loop_verdict" not in first
        else first["loop_verdict"]["loops_asked"]
    )


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options:
    """What `robotmaze experiment2` takes.

    Attributes:
      runs: ESN seeds, from `seed` on.
      steps: length of each tutor dataset (the cued one, and the plain alternation of the
        uncued control).
      closed_loop_steps: steps each ESN drives alone per requested sequence.
      workers: local worker processes, or those of an embedded Dask cluster.
      scheduler: a Dask scheduler's address ("local": an embedded one), or None.
      sequences: what the cued ESNs are asked for (A/B or L/R letters, or "random").
      control_sequences: what the uncued control is asked for (none: no control).
      config: the cued ESN's preset or TOML file.
      robot: a shipped robot's name or a robot file (None: the reference).
      seed: the tutor data's seed and the first ESN's.
      loops: judge each closed loop in this many loops at the pace of its ESN's tutor data
        (`loop_time.run_length`) instead of over `closed_loop_steps` (None).
      max_closed_loop_steps: with `loops`, the longest closed loop.
    """

    runs: int = DEFAULT_RUNS
    steps: int = paper.DATASET_STEPS
    closed_loop_steps: int = paper.CLOSED_LOOP_STEPS
    workers: int = 1
    scheduler: str | None = None
    sequences: tuple[str, ...] = DEFAULT_SEQUENCES
    control_sequences: tuple[str, ...] = DEFAULT_CONTROL_SEQUENCES
    config: str = CUED_CONFIG
    robot: str | None = None
    seed: int = 0
    loops: int | None = None
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS

    def __post_init__(self) -> None:
        loop_time.check_run_length(self.loops, self.max_closed_loop_steps)


def run(options: Options) -> Outcome[RunResult]:
    """The cued tutor dataset (and, for the control, the plain alternation) and the runs
    (`drive_seeds`).

    Raises:
      UsageError: on an invalid sequence, a config that is not cued, or too few steps
        (all checked before any data is generated).
    """
    sequences = check_sequences(options.sequences)
    controls = check_sequences(options.control_sequences)
    if not sequences:
        raise UsageError("--sequences needs at least one sequence for the cued ESN")
    config = cued_config(options.config, options.steps, CUED_CONFIG)
    workers = jobs.workers_used(options.workers, options.scheduler)
    started = time.perf_counter()
    wanted = [training_sequence(options.seed), *(["RL"] if controls else [])]
    made = generate_datasets(
        options.robot,
        wanted,
        steps=options.steps,
        seed=options.seed,
        workers=min(workers, 2),
        scheduler=options.scheduler,
    )
    cued_data, uncued_data = made[0], made[1] if controls else None
    generated = time.perf_counter()
    found, failed = completed(
        functools.partial(
            drive_seeds,
            cued_data,
            uncued_data,
            runs=options.runs,
            closed_loop_steps=options.closed_loop_steps,
            seed=options.seed,
            workers=workers,
            scheduler=options.scheduler,
            sequences=sequences,
            control_sequences=controls,
            config=config,
            robot=options.robot,
            loops=options.loops,
            max_closed_loop_steps=options.max_closed_loop_steps,
        )
    )
    timings = {
        "generate_s": generated - started,
        "runs_s": time.perf_counter() - generated,
        "workers": workers,
    }
    extra = {
        "config": config,
        "cued_data": cued_data,
        "uncued_data": uncued_data,
        "robot": options.robot,
    }
    return Outcome(found, failed, options.runs, timings, extra)


def markdown(results: dict[str, Any]) -> str:
    """The open-loop table beside the paper's, and the sequence accuracies, cued and not."""
    ol = results["open_loop"]
    runs = len(results["seeds"])
    lines = [
        "# Experiment 2: open loop (cued ESN)",
        "",
        "| | NRMSE (range) | NRMSE (std) | R2 | heading RMSE [rad] |",
        "|---|---|---|---|---|",
        f"| ours, mean over {runs} runs | {ol['nrmse']['mean']:.4f} | "
        f"{ol['nrmse_std']['mean']:.4f} | {ol['r2']['mean']:.4f} | "
        f"{ol['heading_rmse_rad']['mean']:.4f} |",
        f"| ours, variance | {ol['nrmse']['var']:.2e} | {ol['nrmse_std']['var']:.2e} | "
        f"{ol['r2']['var']:.2e} | {ol['heading_rmse_rad']['var']:.2e} |",
        *paper.CUED_OPEN_LOOP.markdown_rows(blank_columns=1),
        "",
        f"Measured on {ol['measured_on']}; the paper's on the unwrapped heading.",
        "",
        f"# Closed loop: requested sequences, {run_length(results)}",
        "",
        "| requested | cued ESN: accuracy | runs followed | uncued control: accuracy | "
        "runs followed | uncued: alternation |",
        "|---|---|---|---|---|---|",
    ]
    control = results["uncued_control"]
    for name, cued in results["sequences"].items():
        other = control.get(name)
        if other:
            rest = (
                f"{format_value(other['accuracy'])} | {other['followed_runs']} of "
                f"{other['runs']} | {format_value(mean_of_scored(other['alternation_accuracy']))} |"
            )
        else:
            rest = "not run | - | - |"
        lines.append(
            f"| {name} | {format_value(cued['accuracy'])} | {cued['followed_runs']} of "
            f"{cued['runs']} | " + rest
        )
    lines += [
        "",
        "Accuracy: the fraction of decisions that took the requested loop (mean over runs). "
        "A run *follows* a sequence when every decision matches, with no collision and no "
        "off-course move. Alternation: the fraction of consecutive decisions that differ. "
        "`random`: a fresh random sequence per run, drawn from a seed stream the training "
        "sequence does not use.",
        "",
        f"Training sequence (tutor walls, repeated): `{results['training_sequence']}`",
        "",
    ]
    return "\n".join(lines)
