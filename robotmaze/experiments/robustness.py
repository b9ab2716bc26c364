"""Robustness: does the alternation survive another body, and does retraining restore it?

Conditions (`conditions`): every robot file given, unperturbed; every perturbation spec on
the reference robot; every value of a sweep axis on the reference robot. For each
(`run_condition`, in a worker process):

- tutor: does the tutor itself (with tutor walls, on this body) alternate without collision?
- transfer: ESNs trained on the reference robot's tutor data drive this body;
- retrain: ESNs trained on this body's own tutor data drive it.

The same for cued ESNs (experiment 2): trained on the reference robot's cued data (transfer)
or on this body's (retrain), asked for one sequence (AABB by default).

With `loops` every closed loop is judged in loops (`control.loop_time`): the tutor check,
the transfer and the retrained ESNs drive the steps this body needs for that many loops at
the pace of its own tutor data (the reference data for the reference robot), so a slow body
is asked for as many loops as a fast one.

The experiment (`engine`'s protocol): `Options`, `run` (the inputs checked, then `measure`),
`summarize` (the results JSON: a list of conditions, keys of `ConditionResult.to_dict`), and
from `robustness_report` the `markdown`, the sweep figure (`extra_outputs`) and
`write_recording`.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotmaze.control import loop_time, rollout
from robotmaze.control.tutor import BraitenbergTutor
from robotmaze.errors import UsageError, check_int
from robotmaze.experiments import jobs, paper
from robotmaze.experiments.closed_loop import (
    drive,
    follows,
    follows_in_loops,
    judged_in_loops,
    training_sequence,
)
from robotmaze.experiments.engine import Outcome, completed
from robotmaze.experiments.inputs import generate_datasets, load_model_bytes, model_bytes
from robotmaze.experiments.robustness_report import KINDS, extra_outputs, markdown, write_recording
from robotmaze.learning import dataset
from robotmaze.learning.dataset import Dataset
from robotmaze.learning.progress import OnSteps, StepProgress
from robotmaze.learning.training import train
from robotmaze.reservoir.config import DEFAULT_UNCUED_PRESET, EsnConfig, load_config
from robotmaze.world import variations
from robotmaze.world.itinerary import parse_sequence
from robotmaze.world.maze import MazeLayout
from robotmaze.world.model_files import FAMILY_PREFIX
from robotmaze.world.robot import check_robot, shipped_robots
from robotmaze.world.task import CONTROL_TIMESTEP_S, load
from robotmaze.world.trajectory import Trajectory

DATA_SEED = 0  # Every tutor dataset of the table (the ESN seeds are 0 .. runs - 1).
DEFAULT_PERTURBATIONS = ("friction=0.5", "wheel_gain=0.9")
DEFAULT_SWEEP = "sensor_noise=0,0.01,0.02,0.04,0.08"
DEFAULT_RUNS = 2
CLOSED_LOOP_STEPS = 4_000  # Per run: about 11 decisions.
CUED_CONFIG = "cued_physics"
CUED_SEQUENCE = "AABB"


@dataclasses.dataclass(frozen=True)
class Condition:
    """One body: a robot file (None: the reference) with perturbations (None: none).

    Attributes:
      sweep: (axis, value) when the condition is a point of the sweep.
    """

    name: str
    robot: str | None = None
    perturb: str | None = None
    sweep: tuple[str, float] | None = None

    @property
    def is_reference(self) -> bool:
        """The reference robot unperturbed: its data are the reference data."""
        return self.robot is None and self.perturb is None


def conditions(
    robots: Sequence[str],
    perturbs: Sequence[str],
    sweep: str,
    bodies: int = 0,
    first_body: int = 0,
) -> list[Condition]:
    """The robots unperturbed, then `bodies` bodies of the generated family from seed
    `first_body` on (`family:SEED`), then each perturbation, then each value of the sweep
    ("axis=v1,v2,..."; empty for none)."""
    found = [Condition(name=Path(r).stem, robot=r) for r in robots]
    seeds = range(first_body, first_body + bodies)
    found += [Condition(name=f"{FAMILY_PREFIX}{s}", robot=f"{FAMILY_PREFIX}{s}") for s in seeds]
    found += [Condition(name=f"reference {spec}", perturb=spec) for spec in perturbs]
    if sweep:
        axis, _, values = sweep.partition("=")
        found += [
            Condition(name=f"{axis}={v}", perturb=f"{axis}={v}", sweep=(axis, _sweep_value(v)))
            for v in values.split(",")
        ]
    return found


def _sweep_value(text: str) -> float:
    """One value of a sweep ("axis=v1,v2,..."), a number.

    Raises:
      UsageError: naming the value that is not a number.
    """
    try:
        return float(text)
    except ValueError:
        raise UsageError(
            f"--sweep value {text[:40]!r} is not a number: give AXIS=V1,V2,... such as "
            f"{DEFAULT_SWEEP}"
        ) from None


@dataclasses.dataclass(frozen=True)
class Setup:
    """What every condition shares.

    Attributes:
      config, cued_config: the uncued and cued ESN configs (cued None: no cued ESNs).
      steps: length of every tutor dataset [control steps].
      closed_loop_steps: of the tutor check and of every ESN's closed loop.
      cued_sequence: what the cued ESNs are asked for (L/R or A/B letters).
      training_sequence: the loops the tutor walls force in the cued datasets.
      seeds: the ESN seeds of each kind.
      loops: judge every closed loop in this many loops at the pace of the body's own
        tutor data instead of over `closed_loop_steps` (None).
      max_closed_loop_steps: with `loops`, the longest closed loop.
    """

    config: EsnConfig
    cued_config: EsnConfig | None
    steps: int
    closed_loop_steps: int
    cued_sequence: str
    training_sequence: str
    seeds: tuple[int, ...]
    loops: int | None = None
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS

    def run_length(self, data: Dataset) -> tuple[int, loop_time.LoopTime | None]:
        """The closed loops' steps on the body that made `data`, and the pace they are
        judged at (`loop_time.run_length`; None: judged over all their steps)."""
        return loop_time.run_length(
            data.decision_steps, self.closed_loop_steps, self.loops, self.max_closed_loop_steps
        )

    def planned_steps(self) -> int:
        """The closed loops' steps before any data is made, for the progress bar: with
        `loops`, the budget at the reference robot's pace."""
        if self.loops is None:
            return self.closed_loop_steps
        steps = loop_time.REFERENCE_LOOP_STEPS
        reference = loop_time.LoopTime(steps, first_decision_step=round(steps), loops=1)
        return min(reference.budget(self.loops), self.max_closed_loop_steps)


@dataclasses.dataclass(frozen=True)
class ReferenceModel:
    """An ESN trained on the reference robot's data, for the transfer runs: its model
    file's bytes (shared with the workers, which may share no directory)."""

    seed: int
    model: bytes


@dataclasses.dataclass
class CuedResult:
    """The cued ESNs on one body: per kind, each seed's closed-loop summary."""

    sequence: str
    summaries: dict[str, list[dict[str, Any]]]

    def followed_runs(self, kind: str) -> int:
        """Runs of `kind` that followed the sequence (their "follows": `closed_loop.follows`,
        or `follows_in_loops` when judged in loops)."""
        return sum(s["follows"] for s in self.summaries[kind])

    def accuracy(self, kind: str) -> float:
        """Mean sequence accuracy over the runs of `kind` (a run without decision: 0)."""
        return float(np.mean([s["sequence_accuracy"] or 0.0 for s in self.summaries[kind]]))

    def to_dict(self) -> dict[str, Any]:
        """The JSON entry `cued_sequence_accuracy` of a condition."""
        per = self.summaries
        return {
            "sequence": self.sequence,
            **{kind: self.accuracy(kind) for kind in KINDS},
            "per_run": {k: [s["sequence_accuracy"] for s in per[k]] for k in KINDS},
            "followed_runs": {k: self.followed_runs(k) for k in KINDS},
            "collisions": {k: [s["collisions"] for s in per[k]] for k in KINDS},
            "decisions": {k: [s["decisions_taken"] for s in per[k]] for k in KINDS},
        }


@dataclasses.dataclass
class ConditionResult:
    """Everything measured on one body.

    Attributes:
      tutor: the tutor's rollout summary (tutor walls on).
      tutor_data_collisions: collisions in this body's own tutor dataset.
      nrmse_retrained: open-loop NRMSE of each retrained ESN.
      summaries: per kind, each uncued seed's closed-loop summary.
      cued: the cued ESNs' results (None without them).
      logs: the first seed's rollout of each kind, for the recording.
      loops: the loops every closed loop was judged in (None: judged in steps); the
        uncued ESNs' `closed_loop_steps` are then the budget at this body's pace.
    """

    condition: Condition
    tutor: dict[str, Any]
    tutor_data_collisions: int
    nrmse_retrained: list[float]
    summaries: dict[str, list[dict[str, Any]]]
    closed_loop_steps: int
    cued: CuedResult | None
    logs: dict[str, Trajectory]
    layout: MazeLayout
    loops: int | None = None

    @property
    def tutor_alternates(self) -> bool:
        """The tutor alternates on this body without a collision."""
        return bool(self.tutor["alternation_accuracy"] == 1.0 and self.tutor["collisions"] == 0)

    @property
    def runs(self) -> int:
        return len(self.summaries["transfer"])

    @property
    def open_loop_nrmse(self) -> float:
        """Mean open-loop NRMSE of the retrained ESNs."""
        return float(np.mean(self.nrmse_retrained))

    def alternating_runs(self, kind: str) -> int:
        """Runs of `kind` with no failure at all."""
        return sum(s["alternates"] for s in self.summaries[kind])

    def to_dict(self) -> dict[str, Any]:
        """The JSON entry of the condition (the keys `results/robustness.json` keeps)."""
        c, per = self.condition, self.summaries
        return {
            "condition": c.name,
            "robot": c.robot or "reference",
            "perturb": c.perturb,
            "sweep": c.sweep,
            "tutor_alternates": self.tutor_alternates,
            "tutor_collisions": self.tutor["collisions"],
            "tutor_data_collisions": self.tutor_data_collisions,
            "open_loop_nrmse_retrained": self.open_loop_nrmse,
            **{f"{k}_alternating_runs": self.alternating_runs(k) for k in KINDS},
            **{f"{k}_collisions": [s["collisions"] for s in per[k]] for k in KINDS},
            **{f"{k}_decisions": [s["decisions"] for s in per[k]] for k in KINDS},
            "runs": self.runs,
            "closed_loop_steps": self.closed_loop_steps,
            "loops": self.loops,
            "cued_sequence_accuracy": None if self.cued is None else self.cued.to_dict(),
        }


def train_reference(
    data: Dataset, config: EsnConfig, seed: int, on_steps: OnSteps | None = None
) -> ReferenceModel:
    """Trains an ESN on the reference robot's data, as a model file's bytes."""
    model, result = train(data, config, seed, on_steps=on_steps)
    return ReferenceModel(seed=seed, model=model_bytes(model, result["extra"]))


def _own_data(
    condition: Condition,
    reference: Dataset,
    setup: Setup,
    sequence: str,
    on_steps: OnSteps | None = None,
) -> Dataset:
    """This body's tutor dataset (the reference data for the reference body)."""
    if condition.is_reference:
        return reference
    data, _ = dataset.generate(
        condition.robot,
        sequence=sequence,
        steps=setup.steps,
        seed=DATA_SEED,
        perturb=condition.perturb,
        progress=False,
        on_steps=on_steps,
    )
    return data


def _drive_kinds(
    condition: Condition,
    models: Sequence[ReferenceModel],
    own_data: Dataset,
    config: EsnConfig,
    setup: Setup,
    sequence: str,
    on_steps: OnSteps | None = None,
) -> tuple[dict[str, list[dict[str, Any]]], list[float], dict[str, Trajectory]]:
    """Each seed's transfer ESN (loaded) and retrained ESN drive this body, for the steps
    and with the verdict of `setup.run_length` on its own data; each summary says whether
    it followed `sequence` ("follows").

    Returns:
      Per kind the closed-loop summaries, the retrained ESNs' open-loop NRMSE, and the
      first seed's rollout of each kind.
    """
    summaries: dict[str, list[dict[str, Any]]] = {kind: [] for kind in KINDS}
    nrmse, logs = [], {}
    place = {"robot": condition.robot, "perturb": condition.perturb, "sequence": sequence}
    steps, pace = setup.run_length(own_data)
    for reference in models:
        transfer = load_model_bytes(reference.model)
        retrained, result = train(own_data, config, reference.seed, on_steps=on_steps)
        nrmse.append(result["metrics"]["nrmse"])
        starts = {
            "transfer": (transfer, transfer.metadata["extra"]["closed_loop_start"]),
            "retrain": (retrained, result["extra"]["closed_loop_start"]),
        }
        for kind, (model, start) in starts.items():
            summary, log = drive(
                model, start, steps, seed=reference.seed, on_steps=on_steps, **place
            )
            if pace is None:
                summary["follows"] = follows(summary)
            else:
                summary = judged_in_loops(summary, log, setup.loops, pace)
                summary["follows"] = follows_in_loops(summary, log, setup.loops)
            summaries[kind].append(summary)
            logs.setdefault(kind, log)
    return summaries, nrmse, logs


def run_condition(
    condition: Condition,
    setup: Setup,
    models: dict[str, list[ReferenceModel]],
    reference: dict[str, Dataset],
    on_steps: OnSteps | None = None,
) -> ConditionResult:
    """Tutor check, transfer and retrain (uncued, then cued) for one body; `on_steps` is
    told the tutor, reservoir and closed-loop steps as they are done (`condition_steps`)."""
    env = load(
        condition.robot, tutor_walls=True, time_limit=float("inf"), perturb=condition.perturb
    )
    tutor = BraitenbergTutor(env.task.robot, CONTROL_TIMESTEP_S)
    own_data = _own_data(condition, reference["uncued"], setup, "RL", on_steps)
    steps, _ = setup.run_length(own_data)
    counter = StepProgress("tutor check", "", steps, 0.0, progress=False, on_steps=on_steps)
    with counter:
        checked = rollout.run(env, tutor, steps, progress=False, observer=counter.step)
    tutor_summary = rollout.summarize(env, checked)
    summaries, nrmse, logs = _drive_kinds(
        condition, models["uncued"], own_data, setup.config, setup, "RL", on_steps
    )
    cued = None
    if setup.cued_config is not None:
        cued_data = _own_data(
            condition, reference["cued"], setup, setup.training_sequence, on_steps
        )
        cued_summaries, _, _ = _drive_kinds(
            condition,
            models["cued"],
            cued_data,
            setup.cued_config,
            setup,
            setup.cued_sequence,
            on_steps,
        )
        cued = CuedResult(sequence=setup.cued_sequence, summaries=cued_summaries)
    return ConditionResult(
        condition=condition,
        tutor=tutor_summary,
        tutor_data_collisions=own_data.metadata["collisions"],
        nrmse_retrained=nrmse,
        summaries=summaries,
        closed_loop_steps=steps,
        cued=cued,
        logs=logs,
        layout=env.task.layout,
        loops=setup.loops,
    )


def condition_steps(condition: Condition, setup: Setup) -> int:
    """The steps `run_condition` counts: the tutor check, then per kind (uncued, and cued
    when asked) the body's own dataset (none for the reference body) and, per seed, its
    reservoir steps and two closed loops (transfer and retrain); judged in loops, the closed
    loops as planned (`Setup.planned_steps`: the bar is topped up when a condition ends)."""
    kinds = 1 + (setup.cued_config is not None)
    own = 0 if condition.is_reference else setup.steps
    closed = setup.planned_steps()
    per_seed = setup.steps + len(KINDS) * closed
    return closed + kinds * (own + len(setup.seeds) * per_seed)


def measure(
    chosen: Sequence[Condition],
    setup: Setup,
    *,
    workers: int,
    scheduler: str | None = None,
    progress: bool = True,
) -> list[ConditionResult]:
    """The reference datasets and ESNs, then every condition, in worker processes (or on
    the Dask cluster at `scheduler`).

    Raises:
      FailedRunsError: naming the conditions that raised, with the others' results (none
        when a reference ESN failed: every condition needs them).
    """
    sequences = {"uncued": "RL"}
    configs = {"uncued": setup.config}
    if setup.cued_config is not None:
        sequences["cued"], configs["cued"] = setup.training_sequence, setup.cued_config
    options = {"workers": workers, "scheduler": scheduler}
    made = generate_datasets(
        None,
        list(sequences.values()),
        steps=setup.steps,
        seed=DATA_SEED,
        progress=progress,
        **options,
    )
    reference = dict(zip(sequences, made, strict=True))
    # The transfer ESNs are trained once, on the reference robot, and shared as bytes.
    pairs = [(kind, seed) for kind in sequences for seed in setup.seeds]
    calls = [
        functools.partial(train_reference, reference[kind], configs[kind], seed)
        for kind, seed in pairs
    ]
    labels = [f"reference {kind} ESN seed {seed}" for kind, seed in pairs]
    try:
        trained = jobs.run_jobs(
            calls,
            labels=labels,
            description="reference ESNs",
            unit="ESN",
            progress=progress,
            steps=[reference[kind].steps for kind, _ in pairs],
            **options,
        )
    except jobs.FailedRunsError as failed:
        raise jobs.FailedRunsError([], failed.failures, failed.total) from None
    per_kind = len(setup.seeds)
    models = {kind: trained[i * per_kind : (i + 1) * per_kind] for i, kind in enumerate(sequences)}
    calls = [functools.partial(run_condition, c, setup, models, reference) for c in chosen]
    return jobs.run_jobs(
        calls,
        labels=[f"condition {c.name}" for c in chosen],
        description="conditions",
        unit="condition",
        progress=progress,
        steps=[condition_steps(c, setup) for c in chosen],
        **options,
    )


def summarize(outcome: Outcome[ConditionResult]) -> dict[str, Any]:
    """The results JSON."""
    setup = outcome.extra["setup"]
    return {
        "conditions": [r.to_dict() for r in outcome.runs],
        "config": setup.config.to_dict(),
        "seeds": list(setup.seeds),
        "seconds": outcome.timings["seconds"],
    }


def setup_for(
    config: EsnConfig,
    cued_config: EsnConfig | None,
    *,
    runs: int,
    steps: int,
    closed_loop_steps: int,
    cued_sequence: str,
    loops: int | None = None,
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS,
) -> Setup:
    """The shared setup: seeds 0 .. runs - 1, the cued training sequence of seed 0."""
    return Setup(
        config=config,
        cued_config=cued_config,
        steps=steps,
        closed_loop_steps=closed_loop_steps,
        cued_sequence=cued_sequence,
        training_sequence=training_sequence(DATA_SEED),
        seeds=tuple(range(runs)),
        loops=loops,
        max_closed_loop_steps=max_closed_loop_steps,
    )


def default_robots() -> tuple[str, ...]:
    """Every shipped robot file (`models/robots/*.xml`), as paths."""
    return tuple(str(path) for path in shipped_robots().values())


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options:
    """What `robotmaze robustness` takes.

    Attributes:
      robots: robot files, each a condition unperturbed (default: every shipped robot).
      bodies: this many bodies of the generated family (`family:SEED`), each a condition
        unperturbed, and together the table's "random bodies" row.
      first_body: the family seed of the first of them.
      perturb: perturbation specs, each a condition on the reference robot.
      sweep: "axis=v1,v2,...", one condition per value ("": none).
      runs: ESN seeds per condition and kind.
      steps: length of every tutor dataset.
      closed_loop_steps: of the tutor check and of every ESN's closed loop.
      config, cued_config: the uncued and cued ESN presets or TOML files.
      cued_sequence: what the cued ESNs are asked for ("": no cued ESNs).
      workers: local worker processes, or those of an embedded Dask cluster.
      scheduler: a Dask scheduler's address ("local": an embedded one), or None.
      loops: judge every closed loop in this many loops at the pace of the body's own
        tutor data (`loop_time.run_length`) instead of over `closed_loop_steps` (None).
      max_closed_loop_steps: with `loops`, the longest closed loop.
    """

    robots: tuple[str, ...] = dataclasses.field(default_factory=default_robots)
    bodies: int = 0
    first_body: int = 0
    perturb: tuple[str, ...] = DEFAULT_PERTURBATIONS
    sweep: str = DEFAULT_SWEEP
    runs: int = DEFAULT_RUNS
    steps: int = paper.DATASET_STEPS
    closed_loop_steps: int = CLOSED_LOOP_STEPS
    config: str = DEFAULT_UNCUED_PRESET
    cued_config: str = CUED_CONFIG
    cued_sequence: str = CUED_SEQUENCE
    workers: int = 1
    scheduler: str | None = None
    loops: int | None = None
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS

    def __post_init__(self) -> None:
        loop_time.check_run_length(self.loops, self.max_closed_loop_steps)
        check_int(self.bodies, "bodies", 0, 10_000)
        check_int(self.first_body, "first body", 0, 2**32 - 1)


def run(options: Options, *, progress: bool = True) -> Outcome[ConditionResult]:
    """Checks every input, then runs the table (`measure`; no cued ESNs for an empty
    `cued_sequence`).

    Raises:
      UsageError: on a robot file that breaks the contract, a bad config, sequence,
        perturbation or sweep (before any work).
    """
    uncued = load_config(options.config)
    cued = load_config(options.cued_config) if options.cued_sequence else None
    if options.cued_sequence:
        parse_sequence(options.cued_sequence)
    chosen = conditions(
        options.robots, options.perturb, options.sweep, options.bodies, options.first_body
    )
    for condition in chosen:
        if condition.robot is not None:  # A generated body is written here, once.
            check_robot(condition.robot)
        variations.parse(condition.perturb)
    setup = setup_for(
        uncued,
        cued,
        runs=options.runs,
        steps=options.steps,
        closed_loop_steps=options.closed_loop_steps,
        cued_sequence=options.cued_sequence,
        loops=options.loops,
        max_closed_loop_steps=options.max_closed_loop_steps,
    )
    workers = jobs.workers_used(options.workers, options.scheduler)
    started = time.perf_counter()
    results, failed = completed(
        functools.partial(
            measure,
            chosen,
            setup,
            workers=workers,
            scheduler=options.scheduler,
            progress=progress,
        )
    )
    timings = {"seconds": time.perf_counter() - started, "workers": workers}
    return Outcome(results, failed, len(chosen), timings, {"setup": setup})


__all__ = [
    "Options",
    "extra_outputs",
    "markdown",
    "measure",
    "run",
    "summarize",
    "write_recording",
]
