"""Experiment 1: ESNs trained on the tutor's data alternate on their own (or do not).

For each seed: build an ESN, fit it on the first `train_steps` of the tutor dataset,
test it open loop on the rest (NRMSE, R2), then let it drive the robot alone, without
tutor walls, from where training ended with the reservoir state carried over, for
`closed_loop_steps`. A run *alternates* when it makes no repeated decision, no
collision and no off-course move. With `loops` the run is judged in loops instead
(`control.loop_time`): it drives the steps the body needs for that many loops at the pace
of its tutor data (at most `max_closed_loop_steps`) and alternates when those loops are
completed, alternating, with no failure before the last ends, so a slow body is asked
for as many loops as a fast one. Runs are independent and go to worker processes.

The experiment (`engine`'s protocol): `Options`, `run` (the runs and the reservoir
analysis of the best one), `summarize` (the results JSON, whose keys stay fixed so results
compare across versions), `markdown`, `extra_outputs` (the analysis files) and
`write_recording` (`experiment1_recording`). `drive_seeds` runs the seeds on a dataset in
memory: the study composes it too.
"""

from __future__ import annotations

import dataclasses
import functools
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotmaze.control import loop_time
from robotmaze.errors import UsageError
from robotmaze.experiments import analysis_pipeline, jobs, paper
from robotmaze.experiments.closed_loop import drive_recorded, follow, judged_in_loops
from robotmaze.experiments.engine import Outcome, Writer, completed
from robotmaze.experiments.experiment1_recording import write_recording
from robotmaze.experiments.inputs import generate_datasets, model_bytes
from robotmaze.experiments.jobs import best_and_worst_kept
from robotmaze.experiments.report_text import alternation_verdict
from robotmaze.experiments.run_statistics import mean_timings, mean_var
from robotmaze.learning.dataset import Dataset
from robotmaze.learning.progress import OnSteps
from robotmaze.learning.training import train
from robotmaze.reservoir import targets
from robotmaze.reservoir.config import DEFAULT_UNCUED_PRESET, EsnConfig, load_config
from robotmaze.world.trajectory import Trajectory

__all__ = [
    "Options",
    "RunResult",
    "drive_seeds",
    "extra_outputs",
    "markdown",
    "run",
    "summarize",
    "write_recording",
]

ANALYSIS_DIR = "experiment1_analysis"  # Beside the results JSON, and the .rrd's stem.
DEFAULT_RUNS = 50  # The paper's.
OPEN_LOOP_KEYS = ("nrmse", "nrmse_std", "r2")  # Averaged over runs in the results JSON.
# Closed-loop facts listed per run in the results JSON.
_PER_RUN_KEYS = (
    "decisions",
    "first_failure_step",
    "first_failure_kind",
    "collisions",
    "alternation_accuracy",
)
# With `loops`, each run's verdict in loops (`loop_time.LoopVerdict.to_dict`) is listed too.
LOOP_VERDICT = "loop_verdict"


@dataclasses.dataclass(frozen=True)
class RunResult:
    """One seed's open-loop scores, closed-loop summary and (optionally) its rollouts.

    Attributes:
      control: requested sequence -> the closed-loop summary of this (uncued) ESN asked
        for it: experiment 2's negative control, when `run_seed` was given sequences.
      control_trajectories: "uncued/SEQ" -> those rollouts (kept with `keep`).
      model: the trained ESN's model file bytes, as it was when its closed loop started
        (with `save_model`; the workers may share no directory with the caller).
    """

    seed: int
    open_loop: dict[str, float]
    closed_loop: dict[str, Any]
    timings: dict[str, float]
    trajectory: Trajectory | None = None
    predictions: np.ndarray | None = None
    control: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    control_trajectories: dict[str, Trajectory] = dataclasses.field(default_factory=dict)
    model: bytes | None = None

    def without_rollouts(self) -> RunResult:
        """This run without what only a recording or the analysis needs (the rollouts,
        the predictions and the model bytes)."""
        return dataclasses.replace(
            self, trajectory=None, predictions=None, control_trajectories={}, model=None
        )


def run_seed(
    data: Dataset,
    config: EsnConfig,
    seed: int,
    closed_loop_steps: int,
    *,
    robot: str | None = None,
    perturb: str | None = None,
    keep: bool = False,
    control_sequences: Sequence[str] = (),
    save_model: bool = False,
    on_steps: OnSteps | None = None,
    loops: int | None = None,
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS,
) -> RunResult:
    """Trains one ESN and drives with it, then (from the same start) asks it for each of
    `control_sequences` (an ESN that takes no cues: that same closed loop, scored against
    each, `closed_loop.follow`). With `keep`, the rollouts and predictions stay; with
    `save_model`, the result holds the ESN's model file bytes. `on_steps` is told the
    reservoir and closed-loop steps as they are done (`run_steps` of them). With `loops`,
    the closed loops are as long as `loop_time.run_length` says and judged in loops."""
    started = time.perf_counter()
    model, result = train(data, config, seed, on_steps=on_steps)
    trained = time.perf_counter()
    start = result["extra"]["closed_loop_start"]
    checkpoint = model.checkpoint()
    steps, pace = loop_time.run_length(
        data.decision_steps, closed_loop_steps, loops, max_closed_loop_steps
    )
    driven = drive_recorded(
        model, start, steps, robot=robot, perturb=perturb, seed=seed, on_steps=on_steps
    )
    summary, log = driven.summary, driven.trajectory
    if pace is not None:
        summary = judged_in_loops(summary, log, loops, pace)
    model.restore(checkpoint)
    saved = model_bytes(model, {"closed_loop_start": start}) if save_model else None
    timings = {
        "fit_s": result["timings"]["fit_seconds"],
        "open_loop_s": result["timings"]["run_seconds"],
        "closed_loop_s": time.perf_counter() - trained,
        "total_s": time.perf_counter() - started,
    }
    control, control_trajectories = follow(
        model,
        start,
        control_sequences,
        seed,
        steps,
        robot=robot,
        perturb=perturb,
        keep=keep,
        prefix="uncued",
        driven=driven,
        on_steps=on_steps,
        pace=pace,
        loops=loop_time.DEFAULT_LOOPS if loops is None else loops,
    )
    return RunResult(
        seed=seed,
        open_loop=result["metrics"],
        closed_loop=summary,
        timings=timings,
        trajectory=log if keep else None,
        predictions=result["predictions"] if keep else None,
        control=control,
        control_trajectories=control_trajectories,
        model=saved,
    )


def run_steps(
    data: Dataset,
    closed_loop_steps: int,
    loops: int | None = None,
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS,
) -> int:
    """The steps `run_seed` counts: the dataset's reservoir steps (fit and test) and one
    closed loop (the control sequences re-score it), as long as `loop_time.run_length`
    says."""
    steps, _ = loop_time.run_length(
        data.decision_steps, closed_loop_steps, loops, max_closed_loop_steps
    )
    return data.steps + steps


def drive_seeds(
    data: Dataset,
    config: EsnConfig,
    *,
    runs: int,
    closed_loop_steps: int,
    seed: int = 0,
    workers: int = 1,
    scheduler: str | None = None,
    robot: str | None = None,
    control_sequences: Sequence[str] = (),
    save_model: bool = False,
    progress: bool = True,
    description: str = "ESN runs",
    loops: int | None = None,
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS,
) -> list[RunResult]:
    """`run_seed` for seeds `seed`, `seed + 1`, ... in worker processes (or on the Dask
    cluster at `scheduler`), in seed order; with `save_model`, the best run holds its
    ESN's model file bytes; with `loops`, judged in loops (`run_seed`).

    Only the best and the worst run (`score`) keep their rollouts, for the recordings.

    Raises:
      FailedRunsError: naming the seeds that raised, with the other runs' results.
    """
    job = functools.partial(
        run_seed,
        data,
        config,
        closed_loop_steps=closed_loop_steps,
        robot=robot,
        keep=True,
        control_sequences=control_sequences,
        save_model=save_model,
        loops=loops,
        max_closed_loop_steps=max_closed_loop_steps,
    )
    return jobs.run_seeds(
        job,
        range(seed, seed + runs),
        workers=workers,
        scheduler=scheduler,
        description=description,
        progress=progress,
        keep=_best_and_worst,
        steps=run_steps(data, closed_loop_steps, loops, max_closed_loop_steps),
    )


def _best_and_worst(results: list[RunResult]) -> list[RunResult]:
    return best_and_worst_kept(results, score, RunResult.without_rollouts, worst_too=True)


def score(run: RunResult) -> tuple:
    """Orders runs from worst to best: survival, then decisions, then NRMSE."""
    failure = run.closed_loop["first_failure_step"]
    survived = run.closed_loop["steps"] if failure is None else failure
    return (survived, len(run.closed_loop["decisions"]), -run.open_loop["nrmse"])


def best(results: Sequence[RunResult]) -> RunResult:
    """The best run by `score`."""
    return max(results, key=score)


def worst(results: Sequence[RunResult]) -> RunResult:
    """The worst run by `score`."""
    return min(results, key=score)


def summarize(outcome: Outcome[RunResult]) -> dict[str, Any]:
    """The results JSON of `run`: `measured` and, when it ran, the analysis of the best run."""
    found = outcome.extra
    results = measured(outcome.runs, found["config"], found["data"], outcome.timings)
    analysis = found.get("analysis")
    if analysis is not None:
        results["analysis"] = {
            "seed": best(outcome.runs).seed,
            "pca": analysis.results["pca"],
            "decoding": analysis.results["decoding"],
        }
    return results


def measured(
    runs: Sequence[RunResult], config: EsnConfig, data: Dataset, timings: dict[str, float]
) -> dict[str, Any]:
    """Open-loop table, closed-loop counts, config, seeds and timings of the runs."""
    closed = [r.closed_loop for r in runs]
    judged = bool(closed) and LOOP_VERDICT in closed[0]
    in_loops = {LOOP_VERDICT: [c[LOOP_VERDICT] for c in closed]} if judged else {}
    return {
        "open_loop": {
            **{key: mean_var(r.open_loop[key] for r in runs) for key in OPEN_LOOP_KEYS},
            "measured_on": targets.MEASURED_ON[config.target],
            "paper": paper.UNCUED_OPEN_LOOP.to_dict(),
        },
        "closed_loop": {
            "runs": len(runs),
            "alternating_runs": sum(c["alternates"] for c in closed),
            **{key: [c[key] for c in closed] for key in _PER_RUN_KEYS},
            "steps": closed[0]["steps"] if closed else 0,
            "loops": closed[0][LOOP_VERDICT]["loops_asked"] if judged else None,
            **in_loops,
        },
        "config": config.to_dict(),
        "seeds": [r.seed for r in runs],
        "data": data.metadata,
        "timings": {**timings, "per_run_mean_s": mean_timings(runs)},
    }


def markdown(results: dict[str, Any]) -> str:
    """The open-loop table beside the paper's, and the closed-loop count."""
    ol, cl = results["open_loop"], results["closed_loop"]
    rows = [
        "| | NRMSE (range) | NRMSE (std) | R2 |",
        "|---|---|---|---|",
        f"| ours, mean over {cl['runs']} runs | {ol['nrmse']['mean']:.4f} | "
        f"{ol['nrmse_std']['mean']:.4f} | {ol['r2']['mean']:.4f} |",
        f"| ours, variance | {ol['nrmse']['var']:.2e} | {ol['nrmse_std']['var']:.2e} | "
        f"{ol['r2']['var']:.2e} |",
        *paper.UNCUED_OPEN_LOOP.markdown_rows(),
    ]
    failures = zip(
        results["seeds"],
        cl["decisions"],
        cl["first_failure_step"],
        cl["first_failure_kind"],
        cl["collisions"],
        strict=True,
    )
    return (
        "# Experiment 1: open loop\n\n" + "\n".join(rows) + "\n\n# Closed loop\n\n"
        f"{cl['alternating_runs']} of {cl['runs']} runs {alternation_verdict(cl)} "
        "with no collision, no repeated decision and no off-course move.\n\n"
        "| seed | decisions | first failure | collisions |\n|---|---|---|---|\n"
        + "\n".join(
            f"| {seed} | {d or '-'} | {f'{k} at step {f}' if f is not None else 'none'} | {c} |"
            for seed, d, f, k, c in failures
        )
        + "\n\nConfig: `"
        + str(results["config"])
        + "`\n"
    )


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options:
    """What `robotmaze experiment1` takes.

    Attributes:
      runs: ESN seeds, from `seed` on.
      steps: length of the tutor dataset generated from `seed` (unless `data` is given).
      closed_loop_steps: steps each ESN drives alone.
      workers: local worker processes, or those of an embedded Dask cluster.
      scheduler: a Dask scheduler's address ("local": an embedded one), or None.
      config: the ESN preset or TOML file.
      robot: a shipped robot's name or a robot file (None: the reference).
      seed: the tutor data's seed and the first ESN's.
      data: a tutor dataset file to use instead of generating one.
      analysis_steps: closed-loop steps of the reservoir analysis of the best run (0: none).
      loops: judge each closed loop in this many loops at the pace of the tutor data
        (`loop_time.run_length`) instead of over `closed_loop_steps` (None).
      max_closed_loop_steps: with `loops`, the longest closed loop.
    """

    runs: int = DEFAULT_RUNS
    steps: int = paper.DATASET_STEPS
    closed_loop_steps: int = paper.CLOSED_LOOP_STEPS
    workers: int = 1
    scheduler: str | None = None
    config: str = DEFAULT_UNCUED_PRESET
    robot: str | None = None
    seed: int = 0
    data: Path | None = None
    analysis_steps: int = analysis_pipeline.DEFAULT_STEPS
    loops: int | None = None
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS

    def __post_init__(self) -> None:
        loop_time.check_run_length(self.loops, self.max_closed_loop_steps)


def run(options: Options) -> Outcome[RunResult]:
    """The tutor dataset (generated, or the file `options.data`), the runs
    (`drive_seeds`) and the reservoir analysis of the best one (`extra["analysis"]`).

    Raises:
      UsageError: on a bad config or dataset, or a dataset too short for the config
        (checked before any data is generated).
    """
    config = load_config(options.config)
    if options.data is None and options.steps <= config.train_steps:
        raise UsageError(
            f"--steps {options.steps} leaves nothing to test after the config's "
            f"{config.train_steps} training steps: use --steps {config.train_steps + 1} or more"
        )
    started = time.perf_counter()
    if options.data is not None:
        data = Dataset.load(options.data)
    else:
        (data,) = generate_datasets(
            options.robot,
            ["RL"],
            steps=options.steps,
            seed=options.seed,
            workers=1,
            scheduler=options.scheduler,
        )
    generated = time.perf_counter()
    if data.steps <= config.train_steps:
        raise UsageError(
            f"the dataset has {data.steps} steps; training takes "
            f"{config.train_steps}, so nothing is left to test: use more --steps"
        )
    workers = jobs.workers_used(options.workers, options.scheduler)
    found, failed = completed(
        functools.partial(
            drive_seeds,
            data,
            config,
            runs=options.runs,
            closed_loop_steps=options.closed_loop_steps,
            seed=options.seed,
            workers=workers,
            scheduler=options.scheduler,
            robot=options.robot,
            save_model=options.analysis_steps > 0,
            loops=options.loops,
            max_closed_loop_steps=options.max_closed_loop_steps,
        )
    )
    timings = {
        "generate_s": generated - started,
        "runs_s": time.perf_counter() - generated,
        "workers": workers,
    }
    extra: dict[str, Any] = {"config": config, "data": data, "robot": options.robot}
    if options.analysis_steps > 0:
        extra["analysis"] = _analyse(best(found), options.analysis_steps, options.robot)
    return Outcome(found, failed, options.runs, timings, extra)


def _analyse(top: RunResult, steps: int, robot: str | None) -> analysis_pipeline.Analysis:
    """PCA and decoding (`robotmaze analyse`) of the best run's ESN."""
    with tempfile.TemporaryDirectory(prefix="robotmaze-experiment1-") as folder:
        path = Path(folder) / f"uncued_{top.seed}.npz"
        path.write_bytes(top.model)
        return analysis_pipeline.run_analysis(path, steps=steps, robot=robot)


def extra_outputs(
    outcome: Outcome[RunResult], summary: dict[str, Any], out: Path, rrd: Path
) -> dict[Path, Writer]:
    """The analysis of the best run beside the results: its JSON and figures in
    `experiment1_analysis/`, its recording beside `rrd` (none when it was skipped)."""
    analysis = outcome.extra.get("analysis")
    if analysis is None:
        return {}
    folder = out.parent / ANALYSIS_DIR
    return analysis_pipeline.outputs(
        analysis,
        out=folder / "analysis.json",
        figures_dir=folder,
        rrd=rrd.with_name(f"{ANALYSIS_DIR}.rrd"),
    )
