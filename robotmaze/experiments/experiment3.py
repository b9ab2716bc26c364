"""Experiment 3: both modes in one network, switching mid-run.

One cued ESN (the 8 sensors and the 2 cues, no mode input) is trained on a mixed tutor
dataset (`world.modes`: stretches of uncued alternation and of cued random letters, the
tutor walls forcing both), then drives alone under a test schedule of its own: stretches
of a few loops with the cues off, where it should take the loop other than the one it took
last, and with the cues on, where it should take the loop the cue shows. The switches come
at loop boundaries, and nothing tells the network the mode but whether a cue is lit.

Each run is one (data seed, ESN seed) pair: `data_seeds` mixed datasets, `runs` ESN seeds
on each. A run is scored switch-aware (`control.mode_scoring`): per mode the accuracy, per
stretch the loops it needed to follow the new mode, the decisions around each switch; and
collisions. The summary gives, per mode, the runs at or above `TARGET_ACCURACY` with their
95% Wilson interval.

Where the mode lives (`analysis.mode_states`): the reservoir states of every run's closed
loop are decoded for the mode and for the next decision in each mode, clustered by mode x
next decision, and the loops each switch needed are counted; per run under "mode_states",
pooled in the summary's "mode_states", and (with `figures`) the best run's PCA as a figure.

Harder tasks (`sequences`, `short_modes`): each run's ESN drives again from where its
training ended, once per cued sequence (`world.modes`: "ABAB", "AABB", "random", "runs",
...) under the test spec and, with `short_modes`, under that spec too; the summary's
"harder" tables the accuracies per sequence and spec, with the share of cued decisions
that ask for a repeat of the loop just taken (what alternating by habit gets wrong).

The experiment (`engine`'s protocol): `Options`, `run`, `summarize` (the results JSON: per
run in `runs[]` `cued_accuracy`, `uncued_accuracy`, `switches`, `collisions`, ...),
`markdown` and `write_recording` (the best and the worst run, `experiment3_recording`).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotmaze.analysis import mode_states
from robotmaze.analysis.labels import step_labels
from robotmaze.analysis.mode_states import ModeStates
from robotmaze.control import mode_scoring, posed_rollout, rollout
from robotmaze.control.esn_policy import HEADING_SERIES, esn_closed_loop
from robotmaze.errors import UsageError, check_int, check_seed
from robotmaze.experiments import jobs, paper
from robotmaze.experiments.closed_loop import training_sequence
from robotmaze.experiments.engine import Outcome, Writer, completed
from robotmaze.experiments.experiment2 import CUED_CONFIG
from robotmaze.experiments.experiment3_recording import write_recording
from robotmaze.experiments.inputs import cued_config, generate_one
from robotmaze.experiments.jobs import best_and_worst_kept
from robotmaze.experiments.report_text import format_value
from robotmaze.experiments.run_statistics import mean_of_scored, mean_var, wilson_interval
from robotmaze.learning.dataset import Dataset
from robotmaze.learning.progress import OnSteps, StepProgress
from robotmaze.learning.training import train
from robotmaze.reservoir.config import DEFAULT_UNCUED_PRESET, EsnConfig, load_config
from robotmaze.reservoir.network import Esn
from robotmaze.world.itinerary import RANDOM, loop_sign
from robotmaze.world.maze import arena_layout
from robotmaze.world.modes import (
    CUED,
    DEFAULT_SPEC,
    MODE_LETTERS,
    RUNS,
    TEST_STREAM,
    ModeSchedule,
    check_cued_sequence,
    parse_modes,
    with_modes,
)
from robotmaze.world.trajectory import DECISION, Trajectory

__all__ = [
    "Options",
    "RunResult",
    "extra_outputs",
    "markdown",
    "run",
    "summarize",
    "write_recording",
]

MIXED_CONFIG = "mixed"
TRAINING_MODES = DEFAULT_SPEC  # The tutor dataset's schedule.
TEST_MODES = "cued:2-4,alternate:2-4"  # The closed loop's, drawn from the ESN seed.
# About 31 loops of about 380 steps: at 2 to 4 loops per stretch, 7 to 14 switches.
CLOSED_LOOP_STEPS = 12_000
MIN_SWITCHES = 6  # A run is meant to switch at least this often.
# The mixed datasets' length: the preset trains on 95,000 steps and tests on the rest.
DATASET_STEPS = 100_000
TARGET_ACCURACY = 0.95  # A run meets a mode's target at or above this accuracy.
DEFAULT_RUNS = 10
DEFAULT_DATA_SEEDS = 1
OPEN_LOOP_KEYS = ("nrmse", "nrmse_std", "r2", "heading_rmse_rad")
# The single-mode networks of experiments 1 and 2, driven under the same schedules (with
# `controls`): name -> the loops their tutor data force ("" : experiment 2's random training
# sequence of the data seed) and their preset. The uncued one cannot see the cues; the cued
# one has seen a cue before every loop of its training.
CONTROLS = {
    "uncued_control": ("RL", DEFAULT_UNCUED_PRESET),
    "cued_control": ("", CUED_CONFIG),
}
CONTROL_KEYS = ("cued_accuracy", "uncued_accuracy", "switches", "collisions")
MODE_SERIES = "mode"  # The trajectory series of the mode: 1 cued, 0 uncued.
REQUESTED_SERIES = "requested"  # The requested loop at each step: +1 L, -1 R.
# The harder tasks' cued sequences, by growing complexity (`world.modes`): the suggested
# `--sequences`; none are driven unless asked for.
HARDER_SEQUENCES = ("ABAB", "AABB", RANDOM, RUNS)
SHORT_MODES = "cued:1-2,alternate:1-2"  # The suggested `--short-modes`: stretches of 1-2 loops.
HARDER_KEYS = ("cued_accuracy", "uncued_accuracy", "switches")


@dataclasses.dataclass(frozen=True)
class RunResult:
    """One (data seed, ESN seed) pair: the open-loop scores, the closed loop's summary and
    its switch-aware score (and, with `keep`, the rollout)."""

    data_seed: int
    seed: int
    open_loop: dict[str, float]
    closed_loop: dict[str, Any]
    score: dict[str, Any]
    timings: dict[str, float]
    trajectory: Trajectory | None = None
    controls: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    state_analysis: dict[str, Any] | None = None
    harder: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    state_view: ModeStates | None = None

    def without_rollouts(self) -> RunResult:
        """This run without what only a recording or a figure needs (the rollout, the
        states' projection)."""
        return dataclasses.replace(self, trajectory=None, state_view=None)

    def to_dict(self) -> dict[str, Any]:
        """The run's row of the results JSON."""
        s, c = self.score, self.closed_loop
        follows = [st["loops_to_follow"] for st in s["stretches"][1:]]
        return {
            "data_seed": self.data_seed,
            "seed": self.seed,
            "cued_accuracy": s["cued_accuracy"],
            "uncued_accuracy": s["uncued_accuracy"],
            "switches": s["switches"],
            "switches_followed_within_one_loop": sum(f is not None and f <= 1 for f in follows),
            "collisions": c["collisions"],
            "off_course": c["off_course"],
            "first_collision_step": c["first_collision_step"],
            "decisions": c["decisions_taken"],
            "expected": s["expected"],
            "modes": c["modes"],
            "marks": s["marks"],
            "stretches": s["stretches"],
            "around_switch": s["around_switch"],
            "open_loop": self.open_loop,
            "controls": self.controls,
            "mode_states": self.state_analysis,
            "harder": self.harder,
        }


def test_schedule(spec: str, seed: int, steps: int, sequence: str = RANDOM) -> ModeSchedule:
    """The closed loop's schedule for ESN seed `seed`: from the test stream of the seed, so
    never the training schedule, and the same for every network driven with that seed; its
    cued letters from `sequence` (`world.modes`)."""
    return ModeSchedule.for_steps(spec, seed, steps, stream=TEST_STREAM, sequence=sequence)


def drive_modes(
    model: Esn,
    start: Sequence[float],
    schedule: ModeSchedule,
    steps: int,
    *,
    robot: str | None = None,
    perturb: str | None = None,
    seed: int = 0,
    on_steps: OnSteps | None = None,
    states: np.ndarray | None = None,
) -> tuple[dict[str, Any], dict[str, Any], Trajectory]:
    """Lets a trained ESN drive alone from `start` under `schedule` (cues lit only before
    its cued decisions, for an ESN that takes cues). The ESN's state moves on; `on_steps`
    is told the steps driven; `states`, if given ((steps, units)), receives the reservoir
    state after each step's input (row t: the state that produced step t's heading).

    Returns:
      The rollout's summary (with the schedule's `modes` as far as the run got and the
      `first_collision_step`), its
      switch-aware score (`mode_scoring.score`), and the rollout, with the ESN's heading,
      the requested loop and the mode as series.
    """
    env, policy = esn_closed_loop(model, robot, start=start, seed=seed, perturb=perturb)
    env = with_modes(env, schedule)
    with StepProgress("closed loop", "", steps, 0.0, progress=False, on_steps=on_steps) as count:

        def observe(t: int) -> None:
            count.step(t)
            if states is not None:
                states[t] = model.state

        log = posed_rollout.run(env, policy, steps, progress=False, observer=observe)
    summary = rollout.summarize(env, log, seed=seed)
    taken = summary["decisions_taken"]
    summary["modes"] = schedule.to_dict(len(taken))["modes"]
    # The rollout's first failure applies the alternation rule (a repeat fails), which a
    # cued stretch breaks on purpose: the first collision is reported instead.
    collided = np.flatnonzero(log.collisions)
    summary["first_collision_step"] = int(collided[0]) if collided.size else None
    previous = env.task.itinerary.previous
    summary["previous_loop"] = previous  # The loop known before the first decision ("").
    scored = mode_scoring.score(schedule.modes, schedule.letters, taken, previous)
    log.series[HEADING_SERIES] = log.heading_command.copy()
    log.series.update(_request_series(log, schedule, summary["requested"]))
    return summary, scored, log


def _request_series(
    log: Trajectory, schedule: ModeSchedule, requested: str
) -> dict[str, np.ndarray]:
    """(T,) the requested loop (+1 L, -1 R) and the mode (1 cued, 0 uncued) at every step:
    those of the next decision."""
    index = np.zeros(log.steps, np.int64)
    for event in log.events:
        if event.kind == DECISION:
            index[event.step + 1 :] += 1
    more = schedule.request(len(requested), requested[-1] if requested else "")
    letters = np.array([loop_sign(c) for c in requested + more])
    cued = np.array([schedule.mode(k) == CUED for k in range(len(requested) + 1)], float)
    return {REQUESTED_SERIES: letters[index], MODE_SERIES: cued[index]}


def run_seed(
    data: Dataset,
    data_seed: int,
    seed: int,
    *,
    config: EsnConfig,
    steps: int,
    test_modes: str,
    robot: str | None = None,
    keep: bool = False,
    controls: Sequence[tuple[str, Dataset, EsnConfig]] = (),
    harder: Sequence[tuple[str, str]] = (),
    on_steps: OnSteps | None = None,
    analyse_states: bool = True,
) -> RunResult:
    """Trains the ESN of `seed` on `data` and lets it drive `steps` steps under the test
    schedule of `seed`, its states analysed (`analysis.mode_states`; not with
    `analyse_states` False, which saves the (steps, units) state array and the decoding's
    cross-validation, and leaves "mode_states" None); then again from where
    training ended for each harder task (cued sequence, spec); and each control (name, its
    tutor data, its config) the same way as the first. `on_steps` is told the reservoir and
    closed-loop steps (`run_steps` of them)."""
    started = time.perf_counter()
    model, result = train(data, config, seed, on_steps=on_steps)
    trained = time.perf_counter()
    start = result["extra"]["closed_loop_start"]
    schedule = test_schedule(test_modes, seed, steps)
    checkpoint = model.checkpoint()
    states = np.zeros((steps, model.config.units)) if analyse_states else None
    summary, scored, log = drive_modes(
        model, start, schedule, steps, robot=robot, seed=seed, on_steps=on_steps, states=states
    )
    driven = time.perf_counter()
    view = _mode_states(states, log, summary, scored) if states is not None else None
    del states
    analysed = time.perf_counter()
    tasks = []
    for sequence, spec in harder:
        if sequence == RANDOM and spec == test_modes:  # The closed loop just driven.
            task_summary, task_score, task_schedule = summary, scored, schedule
        else:
            model.restore(checkpoint)
            task_schedule = test_schedule(spec, seed, steps, sequence)
            task_summary, task_score, _ = drive_modes(
                model, start, task_schedule, steps, robot=robot, seed=seed, on_steps=on_steps
            )
        tasks.append(_harder_row(sequence, spec, task_summary, task_score, task_schedule))
    hardened = time.perf_counter()
    found = {}
    for name, control_data, control_config in controls:
        other, other_result = train(control_data, control_config, seed, on_steps=on_steps)
        other_start = other_result["extra"]["closed_loop_start"]
        other_summary, other_score, _ = drive_modes(
            other, other_start, schedule, steps, robot=robot, seed=seed, on_steps=on_steps
        )
        found[name] = {
            **{key: other_score[key] for key in CONTROL_KEYS if key in other_score},
            "collisions": other_summary["collisions"],
            "decisions": other_summary["decisions_taken"],
            "marks": other_score["marks"],
        }
    return RunResult(
        data_seed=data_seed,
        seed=seed,
        open_loop=result["metrics"],
        closed_loop=summary,
        score=scored,
        timings={
            "fit_s": result["timings"]["fit_seconds"],
            "train_s": trained - started,
            "drive_s": driven - trained,
            "mode_states_s": analysed - driven,
            "harder_s": hardened - analysed,
            "controls_s": time.perf_counter() - hardened,
        },
        trajectory=log if keep else None,
        controls=found,
        state_analysis=view.summary if view is not None else None,
        harder=tasks,
        state_view=view if keep else None,
    )


def _mode_states(
    states: np.ndarray, log: Trajectory, summary: dict[str, Any], scored: dict[str, Any]
) -> ModeStates | None:
    """The analysis of a closed loop's states (`analysis.mode_states.analyse`), or None
    when it took no decision or its physics blew up (no states to read after it)."""
    if not summary["decisions_taken"] or rollout.unstable(log) is not None:
        return None
    labels = step_labels(log, arena_layout())
    return mode_states.analyse(states, log, labels, summary["modes"], scored["stretches"])


def _harder_row(
    sequence: str,
    spec: str,
    summary: dict[str, Any],
    scored: dict[str, Any],
    schedule: ModeSchedule,
) -> dict[str, Any]:
    """One harder task's row: its accuracies, switches and collisions, and how its cued
    decisions split into repeats and alternations (`mode_scoring.cued_repeats`)."""
    taken = summary["decisions_taken"]
    follows = [st["loops_to_follow"] for st in scored["stretches"][1:]]
    previous = summary["previous_loop"]
    return {
        "sequence": sequence,
        "test_modes": spec,
        **{key: scored[key] for key in HARDER_KEYS},
        "switches_followed_within_one_loop": sum(f is not None and f <= 1 for f in follows),
        "collisions": summary["collisions"],
        "decisions": taken,
        "modes": summary["modes"],
        "letters": schedule.letters[: len(taken)],
        "marks": scored["marks"],
        **mode_scoring.cued_repeats(schedule.modes, schedule.letters, taken, previous),
    }
    if scored["marks"] and MODE_LETTERS[CUED] != scored.get("first_mode", ""):
        pass
    return ""


def score(run: RunResult) -> tuple:
    """Orders runs from worst to best: the lower of the two accuracies, their mean, then
    fewer collisions."""
    cued = run.score["cued_accuracy"] or 0.0
    uncued = run.score["uncued_accuracy"] or 0.0
    return (min(cued, uncued), cued + uncued, -run.closed_loop["collisions"])


def best(results: Sequence[RunResult]) -> RunResult:
    """The best run by `score`."""
    return max(results, key=score)


def worst(results: Sequence[RunResult]) -> RunResult:
    """The worst run by `score`."""
    return min(results, key=score)


def _kept(results: list[RunResult]) -> list[RunResult]:
    return best_and_worst_kept(results, score, RunResult.without_rollouts, worst_too=True)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options:
    """What `robotmaze experiment3` takes.

    Attributes:
      runs: ESN seeds per dataset, from `seed` on.
      data_seeds: mixed tutor datasets, seeds from `seed` on.
      steps: length of each tutor dataset.
      closed_loop_steps: steps each ESN drives alone.
      workers: local worker processes, or those of an embedded Dask cluster.
      scheduler: a Dask scheduler's address ("local": an embedded one), or None.
      modes: the tutor datasets' mode spec (`world.modes`).
      test_modes: the closed loops' mode spec.
      config: the ESN's preset or TOML file (cued: sensors and cues).
      robot: a shipped robot's name or a robot file (None: the reference).
      seed: the first data seed and the first ESN seed.
      controls: also train and drive the single-mode networks (`CONTROLS`) of each pair
        under the same schedule, on their own tutor data of the data seed.
      sequences: the harder tasks' cued sequences (`world.modes.check_cued_sequence`: L/R
        or A/B letters, "random", "runs"); each run's ESN drives once per sequence under
        `test_modes` (none: no harder task).
      short_modes: a second spec the harder tasks are driven under (short stretches,
        e.g. `SHORT_MODES`), or None.
      figures: a folder for the best run's mode-states figure
        (`analysis.mode_states.FIGURE_NAME`), or None for none.
      states: analyse every run's reservoir states (`analysis.mode_states`); False skips
        it (faster and lighter: no "mode_states" per run, none pooled, no figure).
    """

    runs: int = DEFAULT_RUNS
    data_seeds: int = DEFAULT_DATA_SEEDS
    steps: int = DATASET_STEPS
    closed_loop_steps: int = CLOSED_LOOP_STEPS
    workers: int = 1
    scheduler: str | None = None
    modes: str = TRAINING_MODES
    test_modes: str = TEST_MODES
    config: str = MIXED_CONFIG
    robot: str | None = None
    seed: int = 0
    controls: bool = False
    sequences: tuple[str, ...] = ()
    short_modes: str | None = None
    figures: str | None = None
    states: bool = True


def run(options: Options) -> Outcome[RunResult]:
    """The mixed tutor datasets and the runs, every (data seed, ESN seed) pair.

    Raises:
      UsageError: on a bad mode spec or sequence, a config that is not cued, too few steps
        or counts out of range (all checked before any data is generated).
    """
    parse_modes(options.modes)
    parse_modes(options.test_modes)
    harder = harder_tasks(options)
    runs = check_int(options.runs, "runs", 1, 10_000)
    data_seeds = check_int(options.data_seeds, "data seeds", 1, 1_000)
    seed = check_seed(options.seed)
    config = cued_config(options.config, options.steps, MIXED_CONFIG)
    workers = jobs.workers_used(options.workers, options.scheduler)
    started = time.perf_counter()
    data_seed_list = list(range(seed, seed + data_seeds))
    made = jobs.run_jobs(
        [
            functools.partial(
                generate_one, options.robot, steps=options.steps, seed=s, modes=options.modes
            )
            for s in data_seed_list
        ],
        workers=min(workers, data_seeds),
        scheduler=options.scheduler,
        labels=[f"tutor data seed {s}" for s in data_seed_list],
        description="tutor data",
        unit="dataset",
        steps=[options.steps] * data_seeds,
    )
    controls = _control_inputs(options, data_seed_list, workers) if options.controls else {}
    generated = time.perf_counter()
    pairs = [(i, s) for i in range(data_seeds) for s in range(seed, seed + runs)]
    job = functools.partial(
        run_seed,
        config=config,
        steps=options.closed_loop_steps,
        test_modes=options.test_modes,
        robot=options.robot,
        keep=True,
        harder=harder,
        analyse_states=options.states,
    )
    found, failed = completed(
        lambda: jobs.run_jobs(
            [
                functools.partial(job, made[i], data_seed_list[i], s, controls=controls.get(i, ()))
                for i, s in pairs
            ],
            workers=workers,
            scheduler=options.scheduler,
            labels=[f"data seed {data_seed_list[i]}, seed {s}" for i, s in pairs],
            description="ESN runs",
            keep=_kept,
            steps=[
                run_steps(
                    made[i],
                    options.closed_loop_steps,
                    controls.get(i, ()),
                    _driven_again(harder, options.test_modes),
                )
                for i, _ in pairs
            ],
        )
    )
    timings = {
        "generate_s": generated - started,
        "runs_s": time.perf_counter() - generated,
        "workers": workers,
    }
    extra = {"config": config, "data": made, "robot": options.robot, "options": options}
    return Outcome(found, failed, len(pairs), timings, extra)


def run_steps(
    data: Dataset,
    steps: int,
    controls: Sequence[tuple[str, Dataset, EsnConfig]] = (),
    harder: int = 0,
) -> int:
    """The steps `run_seed` counts: the dataset's reservoir steps and a closed loop, for
    the mixed ESN and for each control, and a closed loop for each of `harder` tasks
    driven anew."""
    own = data.steps + steps * (1 + harder)
    return own + sum(control.steps + steps for _, control, _ in controls)


def harder_tasks(options: Options) -> list[tuple[str, str]]:
    """The harder tasks of `options`: (cued sequence, spec) for each of its `sequences`
    under its `test_modes`, then under its `short_modes` if given.

    Raises:
      UsageError: on a bad sequence, or `short_modes` without `sequences`.
    """
    sequences = list(dict.fromkeys(check_cued_sequence(s) for s in options.sequences))
    if options.short_modes is not None and not sequences:
        raise UsageError(
            f"--short-modes needs --sequences, e.g. --sequences {' '.join(HARDER_SEQUENCES)}"
        )
    specs = [options.test_modes]
    if options.short_modes is not None:
        parse_modes(options.short_modes)
        specs.append(options.short_modes)
    return [(sequence, spec) for spec in specs for sequence in sequences]


def _driven_again(tasks: Sequence[tuple[str, str]], test_modes: str) -> int:
    """How many of `tasks` need a closed loop of their own (not the run's own: "random"
    under the test spec)."""
    return sum(not (sequence == RANDOM and spec == test_modes) for sequence, spec in tasks)


def clean(row: dict[str, Any]) -> bool:
    """Whether a run (its `RunResult.to_dict` row) meets every target at once: both modes at
    or above `TARGET_ACCURACY`, no collision, at least `MIN_SWITCHES` switches."""
    return bool(
        all((row[k] or 0.0) >= TARGET_ACCURACY for k in ("cued_accuracy", "uncued_accuracy"))
        and row["collisions"] == 0
        and row["switches"] >= MIN_SWITCHES
    )


def _control_inputs(
    options: Options, data_seeds: Sequence[int], workers: int
) -> dict[int, list[tuple[str, Dataset, EsnConfig]]]:
    """Per data seed (by index) each control's name, tutor data and config (`CONTROLS`)."""
    wanted = [
        (i, name, sequence or training_sequence(s), preset)
        for i, s in enumerate(data_seeds)
        for name, (sequence, preset) in CONTROLS.items()
    ]
    made = jobs.run_jobs(
        [
            functools.partial(
                generate_one,
                options.robot,
                steps=paper.DATASET_STEPS,
                seed=data_seeds[i],
                sequence=sequence,
            )
            for i, _, sequence, _ in wanted
        ],
        workers=min(workers, len(wanted)),
        scheduler=options.scheduler,
        labels=[f"{name} data seed {data_seeds[i]}" for i, name, _, _ in wanted],
        description="controls' tutor data",
        unit="dataset",
        steps=[paper.DATASET_STEPS] * len(wanted),
    )
    inputs: dict[int, list[tuple[str, Dataset, EsnConfig]]] = {}
    for (i, name, _, preset), data in zip(wanted, made, strict=True):
        inputs.setdefault(i, []).append((name, data, load_config(preset)))
    return inputs


def _mode_rate(accuracies: Sequence[float | None]) -> dict[str, Any]:
    """Mean accuracy, and the runs at or above `TARGET_ACCURACY` with their Wilson interval."""
    met = sum(a is not None and a >= TARGET_ACCURACY for a in accuracies)
    return {
        "accuracy": mean_of_scored(accuracies),
        "runs_at_target": met,
        "runs": len(accuracies),
        "rate": met / len(accuracies) if accuracies else None,
        "wilson_95": [round(v, 4) for v in wilson_interval(met, len(accuracies))],
    }


def _around(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Per kind of switch and offset, the mean over runs of the fraction right."""
    kinds = rows[0]["around_switch"] if rows else {}
    return {
        kind: {
            offset: mean_of_scored(r["around_switch"][kind][offset] for r in rows)
            for offset in kinds[kind]
        }
        for kind in kinds
    }


def _pooled_mode_states(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The runs' mode-state analyses pooled: per decoding question the mean accuracy from
    the states and from the inputs (over the runs where it was measured), the mean
    silhouette per labelling and how many runs each labelling fits best, and per kind of
    switch the loops needed, pooled over runs."""
    found = [r["mode_states"] for r in rows if r["mode_states"] is not None]
    if not found:
        return {"runs_analysed": 0}
    decoding = {
        question: {
            source: mean_of_scored(f["decoding"][question][source] for f in found)
            for source in ("states", "inputs")
        }
        | {"runs": sum(f["decoding"][question]["states"] is not None for f in found)}
        for question in found[0]["decoding"]
    }
    silhouettes = {
        name: mean_of_scored(f["clusters"]["silhouette"][name] for f in found)
        for name in mode_states.LABELLINGS
    }
    fits = [f["clusters"]["best_labelling"] for f in found]
    switching = {}
    for kind in found[0]["switching"]:
        loops = [n for f in found for n in f["switching"][kind]["loops_to_follow"]]
        settled = [n for n in loops if n is not None]
        switching[kind] = {
            "histogram": {str(n): settled.count(n) for n in sorted(set(settled))}
            | {"never": loops.count(None)},
            "mean_settled": float(np.mean(settled)) if settled else None,
        }
    return {
        "runs_analysed": len(found),
        "decoding": decoding,
        "clusters": {
            "silhouette": silhouettes,
            "best_labelling": {name: fits.count(name) for name in mode_states.LABELLINGS},
        },
        "switching": switching,
        "split": mode_states.SPLIT,
    }


def _pooled_harder(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per harder task (in the order driven) the rates of both modes over the runs, the
    mean share of cued repeats and the accuracies on repeats and on alternations, the
    switches and those followed within one loop, and the runs without a collision."""
    tasks = [(t["sequence"], t["test_modes"]) for t in rows[0]["harder"]] if rows else []
    pooled = []
    for k, (sequence, spec) in enumerate(tasks):
        found = [r["harder"][k] for r in rows]
        pooled.append(
            {
                "sequence": sequence,
                "test_modes": spec,
                "cued": _mode_rate([t["cued_accuracy"] for t in found]),
                "uncued": _mode_rate([t["uncued_accuracy"] for t in found]),
                **{
                    key: mean_of_scored(t[key] for t in found)
                    for key in ("repeat_fraction", "repeat_accuracy", "alternation_accuracy")
                },
                "switches": sum(t["switches"] for t in found),
                "followed_within_one_loop": sum(
                    t["switches_followed_within_one_loop"] for t in found
                ),
                "collision_free_runs": sum(t["collisions"] == 0 for t in found),
            }
        )
    return pooled


def summarize(outcome: Outcome[RunResult]) -> dict[str, Any]:
    """The results JSON of `run`: per mode the rates, per run its row, the switches, and
    which runs the recording shows."""
    rows = [r.to_dict() for r in outcome.runs]
    options: Options = outcome.extra["options"]
    follows = [st["loops_to_follow"] for r in rows for st in r["stretches"][1:] if r["stretches"]]
    return {
        "cued": _mode_rate([r["cued_accuracy"] for r in rows]),
        "uncued": _mode_rate([r["uncued_accuracy"] for r in rows]),
        "collision_free_runs": sum(r["collisions"] == 0 for r in rows),
        "clean_runs": {
            "runs": sum(clean(r) for r in rows),
            "wilson_95": [round(v, 4) for v in wilson_interval(sum(map(clean, rows)), len(rows))],
        },
        "switches": {
            "total": sum(r["switches"] for r in rows),
            "min_per_run": min((r["switches"] for r in rows), default=0),
            "followed_within_one_loop": sum(f is not None and f <= 1 for f in follows),
        },
        "around_switch": _around(rows),
        "mode_states": _pooled_mode_states(rows),
        "harder": _pooled_harder(rows),
        "controls": {
            name: {
                "cued": _mode_rate([r["controls"][name]["cued_accuracy"] for r in present]),
                "uncued": _mode_rate([r["controls"][name]["uncued_accuracy"] for r in present]),
                "collision_free_runs": sum(r["controls"][name]["collisions"] == 0 for r in present),
            }
            for name in CONTROLS
            if (present := [r for r in rows if name in r["controls"]])
        },
        "open_loop": {
            key: mean_var(r.open_loop[key] for r in outcome.runs) for key in OPEN_LOOP_KEYS
        }
        if outcome.runs
        else {},
        "runs": rows,
        "closed_loop_steps": options.closed_loop_steps,
        "modes": options.modes,
        "test_modes": options.test_modes,
        "sequences": list(options.sequences),
        "short_modes": options.short_modes,
        "target_accuracy": TARGET_ACCURACY,
        "config": outcome.extra["config"].to_dict(),
        "data": [d.metadata for d in outcome.extra["data"]],
        "recorded": {
            name: [pick.data_seed, pick.seed]
            for name, pick in (("best", best(outcome.runs)), ("worst", worst(outcome.runs)))
        }
        if outcome.runs
        else {},
        "timings": outcome.timings,
    }


def markdown(results: dict[str, Any]) -> str:
    """Per mode the runs at target, the per-run table, and the decisions around a switch."""
    rows = results["runs"]
    target = results["target_accuracy"]
    lines = [
        "# Experiment 3: one ESN, both modes",
        "",
        f"Trained on `{results['modes']}`, driven {results['closed_loop_steps']} steps alone "
        f"under `{results['test_modes']}` (mode switches at loop boundaries).",
        "",
        f"| mode | mean accuracy | runs at >= {target} | rate (95% Wilson) |",
        "|---|---|---|---|",
    ]
    for name, key in (("cues on (sequence)", "cued"), ("cues off (alternation)", "uncued")):
        lines.append(_rate_row(name, results[key]))
    for name, control in results.get("controls", {}).items():
        for mode, key in (("cues on", "cued"), ("cues off", "uncued")):
            lines.append(_rate_row(f"{name.replace('_', ' ')}, {mode}", control[key]))
    s = results["switches"]
    lines += [
        "",
        f"{results['clean_runs']['runs']} of {len(rows)} runs meet every target at once (both "
        f"modes >= {target}, no collision, >= {MIN_SWITCHES} switches); "
        f"{results['collision_free_runs']} without a collision; "
        f"{s['total']} switches ({s['min_per_run']} at least per run), "
        f"{s['followed_within_one_loop']} followed within one loop.",
        "",
        "| data seed | seed | cued | uncued | switches | collisions | decisions | marks |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['data_seed']} | {r['seed']} | {format_value(r['cued_accuracy'])} | "
            f"{format_value(r['uncued_accuracy'])} | {r['switches']} | {r['collisions']} | "
            f"`{r['decisions']}` | `{r['modes']}`<br>`{r['marks']}` |"
        )
    lines += ["", "Fraction right around a switch (0: the new mode's first decision):", ""]
    around = results["around_switch"]
    offsets = list(next(iter(around.values()))) if around else []
    lines += [
        "| switch | " + " | ".join(offsets) + " |",
        "|---|" + "---|" * len(offsets),
    ]
    for kind, values in around.items():
        lines.append(
            f"| {kind.replace('_', ' ')} | "
            + " | ".join(format_value(values[o], 2) for o in offsets)
            + " |"
        )
    lines += [
        "",
        "Cues off: a decision is right when it takes the loop other than the one taken just "
        "before (so after a cued L, R). Cues on: when it takes the cued loop. Marks: 1 right, "
        f"0 wrong, - not scored; modes: {MODE_LETTERS['alternate']} cues off, "
        f"{MODE_LETTERS['cued']} cues on.",
        "",
    ]
    lines += _mode_states_lines(results["mode_states"])
    lines += _harder_lines(results["harder"])
    return "\n".join(lines)


def _mode_states_lines(pooled: dict[str, Any]) -> list[str]:
    """The report's section on where the mode lives (`_pooled_mode_states`)."""
    lines = ["## Where the mode lives", ""]
    if not pooled["runs_analysed"]:
        return [
            *lines,
            "No run's states were analysed (`--no-states`, or no run took a decision with "
            "stable physics).",
            "",
        ]
    lines += [
        f"Over {pooled['runs_analysed']} runs, SVM accuracy on loops never trained on "
        f"({pooled['split']}), from the reservoir states and from the inputs (8 sensors, "
        "2 cues):",
        "",
        "| decoded | states | inputs | runs measured |",
        "|---|---|---|---|",
    ]
    for question, found in pooled["decoding"].items():
        lines.append(
            f"| {mode_states.QUESTIONS.get(question, question)} | "
            f"{format_value(found['states'])} | {format_value(found['inputs'])} | "
            f"{found['runs']} |"
        )
    clusters = pooled["clusters"]
    lines += [
        "",
        "Stem states clustered (silhouette, full state space; higher: better separated "
        "clouds; the four groups beat the two decisions only if the mode splits each "
        "decision's cloud):",
        "",
        "| labelling | mean silhouette | runs it fits best |",
        "|---|---|---|",
    ]
    for name, value in clusters["silhouette"].items():
        lines.append(
            f"| {name.replace('_', ' ')} | {format_value(value)} | "
            f"{clusters['best_labelling'][name]} |"
        )
    lines += ["", "Loops needed to follow a new stretch (0: right from its first loop):", ""]
    lines += ["| switch | loops: switches | mean (settled) |", "|---|---|---|"]
    for kind, found in pooled["switching"].items():
        counts = ", ".join(f"{n}: {c}" for n, c in found["histogram"].items())
        lines.append(
            f"| {kind.replace('_', ' ')} | {counts} | {format_value(found['mean_settled'], 2)} |"
        )
    return [*lines, ""]


def _harder_lines(pooled: Sequence[dict[str, Any]]) -> list[str]:
    """The report's table of the harder tasks (`_pooled_harder`), none without any."""
    if not pooled:
        return []
    lines = [
        "## Harder tasks",
        "",
        "The same ESNs driven again from where training ended, the cued letters from a "
        "sequence (`runs`: random runs of 3-4 equal letters); repeats: the share of cued "
        "decisions asking for the loop just taken again.",
        "",
        "| cued sequence | stretches | cues on | runs at target | repeats | on repeats | "
        "on alternations | cues off | runs at target | switches followed | "
        "collision-free runs |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for task in pooled:
        cued, uncued = task["cued"], task["uncued"]
        lines.append(
            f"| `{task['sequence']}` | `{task['test_modes']}` | {format_value(cued['accuracy'])} "
            f"| {cued['runs_at_target']} of {cued['runs']} | "
            f"{format_value(task['repeat_fraction'], 2)} | "
            f"{format_value(task['repeat_accuracy'])} | "
            f"{format_value(task['alternation_accuracy'])} | "
            f"{format_value(uncued['accuracy'])} | {uncued['runs_at_target']} of "
            f"{uncued['runs']} | {task['followed_within_one_loop']} of {task['switches']} | "
            f"{task['collision_free_runs']} |"
        )
    return [*lines, ""]


def extra_outputs(
    outcome: Outcome[RunResult], summary: dict[str, Any], out: Path, rrd: Path
) -> dict[Path, Writer]:
    """With `Options.figures`, the best run's mode-states figure in that folder
    (`analysis.mode_states.FIGURE_NAME`; none when that run was not analysed)."""
    options: Options = outcome.extra["options"]
    if options.figures is None or not outcome.runs:
        return {}
    top = best(outcome.runs)
    if top.state_view is None:
        return {}
    title = f"Experiment 3, data seed {top.data_seed}, seed {top.seed}"
    return {
        Path(options.figures) / mode_states.FIGURE_NAME: lambda path: mode_states.write_figure(
            top.state_view, path, title
        )
    }


def _rate_row(label: str, m: dict[str, Any]) -> str:
    """One row of the rates table: mean accuracy, runs at the target, rate and interval."""
    low, high = m["wilson_95"]
    return (
        f"| {label} | {format_value(m['accuracy'])} | {m['runs_at_target']} of {m['runs']} "
        f"| {format_value(m['rate'], 2)} [{low:.2f}, {high:.2f}] |"
    )
