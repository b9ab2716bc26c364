"""Where the memory lives, causally: splitter cells, lesions, transplants, the body's share.

One closed loop of a trained ESN (`analysis.collect`) is read four ways: its single units
(`splitter_cells.classify`, with the anchor's statsmodels ANCOVA of the strongest splitter
cell as a check), lesions of its units (`lesions`), transplants of reservoir states and body
poses at the stem's entry (`transplants`), and the next decision read from the body alone
(`body_signal`). `measure` runs them at the sizes of `MemoryOptions`; the lesion and
transplant runs are closed loops of their own, the costly part, each started from a passage
of the recorded run.

An alternating closed loop never repeats a loop, so it has no LL or RR crossing and no
prospective or retrospective cell can be told. `forced_run` drives the tutor through
`FORCED_SEQUENCE` (RRLL: every kind of crossing) and runs the reservoir open loop on what
its sensors saw; there the readout plays no part (it feeds nothing back), so the cells found
are those of the reservoir itself, trained or not: the untrained control of the closed loop.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from typing import Any

import numpy as np

from robotmaze.analysis import lesions, splitter_cells, transplants
from robotmaze.analysis.body_signal import body_decoding
from robotmaze.analysis.labels import StepLabels, step_labels
from robotmaze.errors import UsageError
from robotmaze.learning import dataset
from robotmaze.learning.dataset import Dataset
from robotmaze.reservoir.network import Esn
from robotmaze.world.maze import arena_layout
from robotmaze.world.trajectory import Trajectory

DEFAULT_LESION_DOSES = (0.10,)  # `analyse`'s default: one dose, each kind (a few seconds).
DEFAULT_LESION_RUNS = 1  # Closed loops per lesion (from the first passages of the run).
FIGURE_CELLS = 6  # Splitter cells drawn (`stem_traces`), the strongest first.
DEFAULT_TRANSPLANT_RUNS = 1  # Passages transplanted (4 closed loops each).
FORCED_SEQUENCE = "RRLL"  # The tutor's forced loops: LL, LR, RR and RL crossings alike.


@dataclasses.dataclass(frozen=True)
class MemoryOptions:
    """How much of the costly part `measure` runs.

    Attributes:
      lesion_doses: fractions of the units silenced, each in [0, 1]; 0 is one control row.
      lesion_kinds: unit sets (`lesions.LESION_KINDS`).
      lesion_runs: closed loops per lesion (0: no lesion).
      lesion_steps: steps of each.
      lesion_data: the model's tutor dataset: with it every lesion is also refitted.
      lesion_seed: the seed of the random unit sets.
      transplant_runs: passages transplanted (0: none).
      transplant_steps: steps of each transplant run.
      forced_steps: steps of the tutor run through `FORCED_SEQUENCE` whose sensors drive
        the reservoir open loop (`forced_run`; 0: none).
    """

    lesion_doses: tuple[float, ...] = DEFAULT_LESION_DOSES
    lesion_kinds: tuple[str, ...] = lesions.LESION_KINDS
    lesion_runs: int = DEFAULT_LESION_RUNS
    lesion_steps: int = lesions.LESION_STEPS
    lesion_data: Dataset | None = None
    lesion_seed: int = 0
    transplant_runs: int = DEFAULT_TRANSPLANT_RUNS
    transplant_steps: int = transplants.TRANSPLANT_STEPS
    forced_steps: int = 0

    def __post_init__(self) -> None:
        bad = [d for d in self.lesion_doses if not 0.0 <= d <= 1.0]
        if bad:
            raise UsageError(f"lesion doses are fractions of the units in [0, 1], got {bad}")
        unknown = sorted(set(self.lesion_kinds) - set(lesions.LESION_KINDS))
        if unknown:
            raise UsageError(
                f"lesion kinds must be among {', '.join(lesions.LESION_KINDS)}, got {unknown}"
            )
        if min(self.lesion_runs, self.transplant_runs, self.forced_steps) < 0:
            raise UsageError("lesion runs, transplant runs and forced steps must be >= 0")


def measure(
    model: Esn,
    states: np.ndarray,
    trajectory: Trajectory,
    labels: StepLabels,
    options: MemoryOptions = MemoryOptions(),
    *,
    robot: str | os.PathLike | None = None,
    seed: int = 0,
    transplant_logs: list[Trajectory] | None = None,
) -> dict[str, Any]:
    """The memory results of one closed loop (`states`, `trajectory`, `labels`) of `model`,
    a trained ESN as its file holds it (its noise generator where the runs restart it).
    The transplant runs' trajectories are appended to `transplant_logs` if given (for
    `record`).

    Returns:
      JSON-ready: "splitter_fraction", "prospective_fraction", "retrospective_fraction",
      "place_fraction", "head_direction_fraction", "cells" (the rest of
      `splitter_cells.classify`), "reference" (statsmodels' ANCOVA of the strongest
      splitter cell, None without one), "lesion" (one row per kind, dose and fit:
      {kind, dose, refit, units, splitters, runs, alternating, decisions, failures}),
      "transplant" (`transplants.transplant`), "body" (`body_signal.body_decoding`),
      "forced" (`forced_cells`; None without forced steps). The prospective and
      retrospective fractions are the forced run's when it was made (the closed loop has
      none), "fractions_from" says which.
    """
    cells = splitter_cells.classify(states, trajectory, labels)
    tests = cells.pop("_ancova")
    crossings = splitter_cells.stem_crossings(trajectory, labels)
    found: dict[str, Any] = {
        key: cells.pop(key)
        for key in (
            "splitter_fraction",
            "prospective_fraction",
            "retrospective_fraction",
            "place_fraction",
            "head_direction_fraction",
        )
    }
    found["cells"] = cells
    found["reference"] = _reference(states, crossings, tests.get("splitter"))
    passages = transplants.passages(states, trajectory, crossings)
    splitter_f = tests["splitter"].f if "splitter" in tests else None
    found["lesion"] = lesion_table(
        model, passages, splitter_f, set(cells["splitter_cells"]), options, robot=robot, seed=seed
    )
    decide = transplants.closed_loop_decider(
        model, steps=options.transplant_steps, robot=robot, seed=seed, logs=transplant_logs
    )
    found["transplant"] = transplants.transplant(passages, options.transplant_runs, decide)
    found["body"] = body_decoding(states, trajectory, labels)
    found["forced"] = None
    found["fractions_from"] = "closed loop"
    if options.forced_steps:
        found["forced"] = forced_cells(model, found, options, robot=robot, seed=seed)
        for key in ("prospective_fraction", "retrospective_fraction"):
            found[key] = found["forced"][key]
        found["fractions_from"] = f"closed loop; prospective, retrospective: {FORCED_SEQUENCE}"
    for row in found["lesion"]:
        row.pop("_units")
    return found


@dataclasses.dataclass(frozen=True)
class MemoryRecord:
    """What a recording shows of the memory results: the arrays behind them, not for JSON.

    Attributes:
      unit: the strongest splitter cell (largest trajectory F), None without one.
      activity: (T,) its state at each step of the closed loop (empty without one).
      splitter_cells: (S,) the splitter cells, strongest first.
      loadings: (S, 3) each splitter cell's correlation with PC1-PC3 over the closed loop
        (0 for a unit or component that does not vary).
      prefers: (S,) the trajectory over which each splitter cell's mean stem activity is
        the higher, "LR" or "RL".
      transplant: the first "state" transplant (`transplants.first_state_run`), or None.
    """

    unit: int | None
    activity: np.ndarray
    splitter_cells: np.ndarray
    loadings: np.ndarray
    prefers: np.ndarray
    transplant: transplants.TransplantRun | None


def record(
    states: np.ndarray,
    projection: np.ndarray,
    trajectory: Trajectory,
    labels: StepLabels,
    found: dict[str, Any],
    transplant_logs: list[Trajectory],
    transplant_runs: int,
) -> MemoryRecord:
    """The `MemoryRecord` of `measure`'s results `found` on the closed loop (`states`, its
    PCA `projection` (T, 3), `trajectory`, `labels`), from the `transplant_logs` it kept
    over `transplant_runs` passages."""
    states = np.asarray(states, dtype=np.float64)
    cells = np.asarray(found["cells"]["splitter_cells"], dtype=np.int64)
    crossings = splitter_cells.stem_crossings(trajectory, labels)
    means = crossings.mean_activity(states)[:, cells]
    kinds = crossings.kind
    lr, rl = splitter_cells.COMPARISONS["splitter"]
    higher = (
        means[kinds == lr].mean(axis=0) >= means[kinds == rl].mean(axis=0)
        if cells.size
        else np.empty(0, dtype=bool)
    )
    passages = transplants.passages(states, trajectory, crossings)
    return MemoryRecord(
        unit=int(cells[0]) if cells.size else None,
        activity=states[:, cells[0]].copy() if cells.size else np.empty(0),
        splitter_cells=cells,
        loadings=correlations(states[:, cells], projection),
        prefers=np.where(higher, lr, rl),
        transplant=transplants.first_state_run(passages, transplant_runs, transplant_logs),
    )


def correlations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m): the Pearson correlation of each column of `a` (T, n) with each column of
    `b` (T, m), 0 where a column does not vary."""
    a = np.asarray(a, dtype=np.float64) - np.mean(a, axis=0)
    b = np.asarray(b, dtype=np.float64) - np.mean(b, axis=0)
    norms = np.outer(np.linalg.norm(a, axis=0), np.linalg.norm(b, axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norms > 0, (a.T @ b) / np.where(norms > 0, norms, 1.0), 0.0)


def forced_cells(
    model: Esn,
    found: dict[str, Any],
    options: MemoryOptions,
    *,
    robot: str | os.PathLike | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """`splitter_cells.classify` of `forced_run` (without the cell lists), and under
    "lesioned", for each lesion of `found["lesion"]` (once per kind and dose: open loop, the
    readout plays no part), the lesioned reservoir's splitter fraction on the same inputs
    and the splitter cells that appeared and vanished among the units left, as the
    anchor's `dynamics_reorganisation_SC` counts them (None when either run has too few
    crossings for the test)."""
    trajectory, states, data = forced_run(model, options.forced_steps, robot=robot, seed=seed)
    labels = step_labels(trajectory, arena_layout())
    cells = splitter_cells.classify(states, trajectory, labels)
    cells.pop("_ancova")
    intact = set(cells["splitter_cells"])
    forced = {k: v for k, v in cells.items() if not k.endswith("_cells")}
    forced["lesioned"] = []
    done = set()
    for row in found["lesion"]:
        if row["kind"] == "none" or (row["kind"], row["dose"]) in done:
            continue
        done.add((row["kind"], row["dose"]))
        silenced = row["_units"]
        lesioned = open_loop_states(lesions.silence(model, silenced), data)
        after = splitter_cells.classify(lesioned, trajectory, labels)
        after.pop("_ancova")
        now, alive = set(after["splitter_cells"]), set(range(model.config.units)) - set(silenced)
        measured = None not in (after["splitter_fraction"], forced["splitter_fraction"])
        forced["lesioned"].append(
            {
                "kind": row["kind"],
                "dose": row["dose"],
                "splitter_fraction": after["splitter_fraction"],
                "appeared": len(now - intact) if measured else None,
                "vanished": len((intact & alive) - now) if measured else None,
            }
        )
    return forced


def forced_run(
    model: Esn,
    steps: int,
    *,
    sequence: str = FORCED_SEQUENCE,
    robot: str | os.PathLike | None = None,
    seed: int = 0,
) -> tuple[Trajectory, np.ndarray, Dataset]:
    """The tutor forced through `sequence` for `steps` (`learning.dataset.generate`, its
    heading noise from `seed`) and `model`'s reservoir run open loop on its inputs
    (`open_loop_states`): (the tutor's trajectory, the states (steps, units), its data)."""
    data, log = dataset.generate(robot, sequence=sequence, steps=steps, seed=seed, progress=False)
    return log, open_loop_states(model, data), data


def open_loop_states(model: Esn, data: Dataset) -> np.ndarray:
    """(steps, units): a copy of `model`'s reservoir run on `data`'s inputs from its state
    (the model itself does not move on)."""
    esn = copy.deepcopy(model)
    _, states = esn.run(data.inputs(cues=esn.config.cued), yaw=data.pose[:, 2])
    return states


def stem_traces(
    states: np.ndarray, trajectory: Trajectory, labels: StepLabels, cells: list[int]
) -> dict[str, np.ndarray]:
    """kind -> (crossings, steps, cells): the activity of `cells` over the first steps of each
    crossing of that kind, every crossing cut to the kind's shortest (as the anchor does)."""
    crossings = splitter_cells.stem_crossings(trajectory, labels)
    traces = {}
    for kind in np.unique(crossings.kind):
        chosen = crossings.kind == kind
        start, stop = crossings.start[chosen], crossings.stop[chosen]
        length = int((stop - start).min())
        rows = np.asarray(states)[start[:, None] + np.arange(length)]
        traces[str(kind)] = rows[:, :, cells]
    return traces


def _reference(
    states: np.ndarray, crossings: splitter_cells.Crossings, test: splitter_cells.Ancova | None
) -> dict[str, Any] | None:
    """statsmodels' ANCOVA (the anchor's call) of the strongest splitter cell, beside ours."""
    if test is None or test.significant().size == 0:
        return None
    unit = int(test.significant()[0])
    chosen = np.isin(crossings.kind, splitter_cells.COMPARISONS["splitter"])
    values = crossings.mean_activity(states)[chosen, unit]
    reference = splitter_cells.reference_ancova(
        values, crossings.kind[chosen], crossings.lateral[chosen], crossings.heading[chosen]
    )
    return {"unit": unit, **reference, "ours_f": float(test.f[unit]), "ours_p": float(test.p[unit])}


def lesion_table(
    model: Esn,
    passages: list[transplants.Passage],
    splitter_f: np.ndarray | None,
    splitters: set[int],
    options: MemoryOptions,
    *,
    robot: str | os.PathLike | None = None,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """One row per (kind, dose, refit): the closed loops of the lesioned ESN from the first
    `options.lesion_runs` passages, and how many alternate (and, under "_units", the units
    silenced, for `forced_cells`; not for JSON). Dose 0 is one row, kind "none".
    A kind that needs a ranking it lacks (no crossings of both kinds: no F) is skipped."""
    starts = [(p.state, p.pose) for p in passages[: options.lesion_runs]]
    if not starts:
        return []
    units = model.config.units
    offset = model.n_features - units
    weights = model.Wout[offset:]
    fits = (False, True) if options.lesion_data is not None else (False,)
    rows = []
    for dose in sorted(set(options.lesion_doses)):
        count = round(dose * units)
        kinds = ("none",) if count == 0 else options.lesion_kinds
        for kind in kinds:
            if kind == "splitter" and splitter_f is None:
                continue
            chosen = (
                np.empty(0, dtype=np.int64)
                if kind == "none"
                else lesions.lesion_units(
                    kind,
                    count,
                    units=units,
                    splitter_f=splitter_f,
                    readout_weights=weights,
                    seed=options.lesion_seed,
                )
            )
            for refit in fits:
                driven = lesions.refit(model, chosen, options.lesion_data) if refit else model
                runs = lesions.lesion_runs(
                    driven, chosen, starts, steps=options.lesion_steps, robot=robot, seed=seed
                )
                rows.append(
                    {
                        "kind": kind,
                        "dose": dose,
                        "refit": refit,
                        "units": int(chosen.size),
                        "splitters": len(splitters.intersection(chosen.tolist())),
                        "runs": len(runs),
                        "alternating": sum(r["alternates"] for r in runs),
                        "decisions": [r["decisions"] for r in runs],
                        "failures": [r["failure"] for r in runs],
                        "_units": chosen,
                    }
                )
    return rows
