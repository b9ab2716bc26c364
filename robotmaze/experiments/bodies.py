"""Measure before curing: the default ESN on the body family, judged in loops.

For each generated body (`world.robot_family`, bodies 0..N-1) and each data seed, one run:

1. A probe: the tutor drives the body with tutor walls for `PROBE_STEPS` (doubled up to
   `MAX_PROBE_STEPS` until it has made two decisions) to measure its loop time
   (`control.loop_time`), and the wheels' step response gives the wheel lag.
2. The body's tutor dataset (`learning.dataset.generate`, the data seed): the config's
   `train_steps` to fit, then `test_loops` of the body's loop times to test open loop, so a
   slow body is tested on as many loops as a fast one (`data_steps`).
3. The default ESN trained on it as `robotmaze train` does (`learning.training.train`, the
   ESN seed the data seed, so every body gets the same reservoir matrices), then driven
   alone from where training ended for the steps this body needs for K loops at the pace of
   its own dataset (`closed_loop.drive_loops`), judged in loops (`loop_time.judge`).
4. The control: the tutor's own run on the body, the dataset's run itself, judged over its
   first K loops by the same verdict. Runs where the tutor fails are counted and reported
   apart; the ESN's success rate is over the runs where it succeeded.

Per run: the verdicts, the first failure's kind, step and place (x, y and the maze zone),
the open-loop scores, and the body's traits, drawn (`robot_family.Body`) and measured (loop
steps, speed per step, wheel lag). The summary: success rates with Wilson 95% intervals,
failures by kind and zone, and per trait the point-biserial correlation with failure
(`trait_correlations`, which says why that and not a fitted model).

Every random choice comes from the options: the bodies from their family seeds, the data
seeds from `seed` on (`seed`, `seed + 1`, ...), the ESN and the closed loop's task from the
data seed.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from dm_control import mjcf
from matplotlib.figure import Figure

from robotmaze.control import loop_time, rollout
from robotmaze.errors import check_int, check_seed
from robotmaze.experiments import jobs
from robotmaze.experiments.closed_loop import drive_loops
from robotmaze.experiments.run_statistics import wilson_interval
from robotmaze.files import atomic_path, published_together, write_report, write_result
from robotmaze.learning import dataset
from robotmaze.learning.progress import OnSteps
from robotmaze.learning.training import train
from robotmaze.reservoir.config import DEFAULT_UNCUED_PRESET, EsnConfig, load_config
from robotmaze.world import robot_family
from robotmaze.world.maze import arena_layout
from robotmaze.world.robot import WHEEL_ACTUATORS
from robotmaze.world.trajectory import Trajectory

DEFAULT_BODIES = 30
DEFAULT_DATA_SEEDS = 2
PROBE_STEPS = 2_500  # Tutor steps that hold 2 decisions at up to about 1200 steps a loop.
MAX_PROBE_STEPS = 5_000  # The probe doubles up to this before the tutor is deemed stuck.
# Loop times of held-out tutor data after the fit: the default 50,000-step dataset leaves
# 5,000 steps after its 45,000 to fit, about 13 loops of the reference robot (about 395
# steps a loop).
TEST_LOOPS = 13
MAX_CLOSED_LOOP_STEPS = loop_time.MAX_CLOSED_LOOP_STEPS
# The wheel step response: at rest for `robot_family.SETTLE_S`, then the paper's forward
# speed commanded on both wheels for `WHEEL_RESPONSE_S`; the last `SETTLED_SHARE` of it is
# the speed reached, and the lag is the time to (1 - 1/e) of that (a first-order time
# constant).
WHEEL_RESPONSE_S = 2.0
SETTLED_SHARE = 0.25
LAG_FRACTION = 1.0 - math.exp(-1.0)
# A failure's place: the first zone (`world.maze.ZONES`) that holds it, intersections first
# (they overlap the stem's and the loops' ends), else "outside".
ZONE_ORDER = ("left_intersection", "right_intersection", "stem", "top_loop", "bottom_loop")
OUTSIDE = "outside"
# Verdicts without a failure event: fewer than K loops within the budget, or a repeat that
# `rollout.first_failure` did not name.
TOO_FEW_LOOPS = "too_few_loops"
NOT_ALTERNATED = "not_alternated"
# Traits whose correlation with failure is reported, with their units.
MEASURED_TRAITS = {
    "loop_steps": "steps",
    "speed_m_per_step": "m",
    "wheel_lag_s": "s",
}
FIGURE_DPI = 110
FIGURE_TRAITS = 8  # Panels of the figure: the measured traits, then the most correlated.


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options:
    """What scripts/bodies.py takes.

    Attributes:
      bodies: the family's bodies 0..bodies-1.
      data_seeds: tutor datasets per body, seeds `seed`, `seed + 1`, ...
      seed: the first data seed (also the ESN's and the closed loop's seed).
      loops: K, the loops a run must complete, alternating, with no failure.
      test_loops: the body's loop times of held-out data after the config's train_steps.
      config: the ESN preset or TOML file (default: `robotmaze train`'s).
      ranges: a ranges TOML for the family (None: its defaults).
      workers: local worker processes (or those of an embedded Dask cluster).
      scheduler: a Dask scheduler's address ("local": an embedded one), or None.
      max_closed_loop_steps: the longest closed loop (a very slow body's budget is cut).
      progress: a bar counting the steps.
    """

    bodies: int = DEFAULT_BODIES
    data_seeds: int = DEFAULT_DATA_SEEDS
    seed: int = 0
    loops: int = loop_time.DEFAULT_LOOPS
    test_loops: int = TEST_LOOPS
    config: str = DEFAULT_UNCUED_PRESET
    ranges: Path | None = None
    workers: int = 1
    scheduler: str | None = None
    max_closed_loop_steps: int = MAX_CLOSED_LOOP_STEPS
    progress: bool = True

    def checked(self) -> Options:
        """These options, or UsageError naming the bad one."""
        check_int(self.bodies, "bodies", 1, 100_000)
        check_int(self.data_seeds, "data seeds", 1, 1_000)
        check_seed(self.seed)
        check_int(self.loops, "loops", 1, 10_000)
        check_int(self.test_loops, "test loops", 1, 10_000)
        check_int(self.workers, "workers", 1, 10_000)
        check_int(self.max_closed_loop_steps, "max closed-loop steps", 1, dataset.MAX_STEPS)
        return self


# The body's measured traits.


def wheel_lag_s(xml: str) -> float | None:
    """The wheels' lag [s]: the first-order time constant of the left wheel's step response.

    The robot file `xml` stands on a flat floor with the arena's physics (as
    `robot_family.driving_tilt_deg` does), at rest for `robot_family.SETTLE_S`; then both
    wheels are commanded the paper's forward speed (0.4 m/s over the wheel radius) for
    `WHEEL_RESPONSE_S`. The lag is the time the wheel's angular velocity takes to reach
    `LAG_FRACTION` of the speed it settles at (the mean over the last `SETTLED_SHARE`):
    one physics step for wheels that follow at once, longer for a weak actuator (low kv or
    force range) on a heavy body; measured in whole physics steps (5 ms). None if the
    wheel does not turn forward.
    """
    robot = mjcf.from_xml_string(xml)
    scene = mjcf.RootElement()
    scene.option.timestep = robot_family.PHYSICS_TIMESTEP_S
    scene.option.integrator = "implicitfast"
    scene.worldbody.add("geom", type="plane", size=[4, 4, 0.1])
    scene.attach(robot).add("freejoint")
    physics = mjcf.Physics.from_mjcf_model(scene)
    model, data = physics.model.ptr, physics.data.ptr
    name = f"{robot.model}/{WHEEL_ACTUATORS[0]}"
    actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
    wheel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    dof = int(model.jnt_dofadr[model.actuator_trnid[actuator, 0]])
    mujoco.mj_step(model, data, round(robot_family.SETTLE_S / robot_family.PHYSICS_TIMESTEP_S))
    data.ctrl[:] = robot_family.CONTRACT_FORWARD_SPEED_M_PER_S / float(model.geom_size[wheel, 0])
    steps = round(WHEEL_RESPONSE_S / robot_family.PHYSICS_TIMESTEP_S)
    speeds = np.empty(steps)
    for t in range(steps):
        mujoco.mj_step(model, data)
        speeds[t] = data.qvel[dof]
    settled = float(speeds[-max(1, round(SETTLED_SHARE * steps)) :].mean())
    if not settled > 0:
        return None
    reached = int(np.argmax(speeds >= LAG_FRACTION * settled))
    return (reached + 1) * robot_family.PHYSICS_TIMESTEP_S


def speed_m_per_step(pose: np.ndarray) -> float:
    """The median distance the chassis moves in one control step [m] (the drive asks for
    `control.drive.SPEED_M_PER_STEP`; lagging or dragging bodies make less)."""
    return float(np.median(np.hypot(*np.diff(pose[:, :2], axis=0).T)))


def zone_of(x: float, y: float) -> str:
    """The part of the maze that holds (x, y) (`ZONE_ORDER`), or `OUTSIDE`."""
    layout = arena_layout()
    return next((z for z in ZONE_ORDER if layout.zone_contains(z, x, y)), OUTSIDE)


def data_steps(pace: loop_time.LoopTime, train_steps: int, test_loops: int) -> int:
    """The tutor dataset's length for a body of this `pace`: the config's `train_steps` to
    fit, then `test_loops` loop times to test open loop, at most `dataset.MAX_STEPS`."""
    return min(dataset.MAX_STEPS, train_steps + math.ceil(test_loops * pace.loop_steps))


def place(step: int, log: Trajectory) -> dict[str, Any]:
    """Where the robot was at `step` (the last step if beyond): x, y [m] and the zone."""
    x, y = (float(v) for v in log.pose[min(step, log.steps - 1), :2])
    return {"failure_x_m": x, "failure_y_m": y, "failure_zone": zone_of(x, y)}


def verdict_row(verdict: loop_time.LoopVerdict, log: Trajectory) -> dict[str, Any]:
    """A verdict as a results entry (`LoopVerdict.to_dict`), its failure's kind (or why it
    failed without one, `TOO_FEW_LOOPS`, `NOT_ALTERNATED`) and place (`place`)."""
    row = verdict.to_dict()
    if verdict.success:
        return {**row, "failure_x_m": None, "failure_y_m": None, "failure_zone": None}
    if verdict.failure is None:
        row["failure_kind"] = NOT_ALTERNATED if not verdict.alternated else TOO_FEW_LOOPS
        return {**row, **place(log.steps - 1, log)}
    return {**row, **place(verdict.failure[0], log)}


def drawn_traits(body: robot_family.Body) -> dict[str, Any]:
    """The body's drawn traits (`Body`), with its ctrlrange's margin over the contract's
    speed requirement."""
    traits = body.to_dict()
    traits["sensor_angles_deg"] = list(body.sensor_angles_deg)
    need = robot_family.speed_requirement_rad_s(body.wheel_radius_m, body.track_width_m)
    traits["speed_requirement_rad_s"] = need
    traits["ctrlrange_margin"] = body.ctrlrange_rad_s / need
    return traits


# The jobs.


def probe(
    body: int,
    data_seed: int,
    ranges: robot_family.Ranges,
    on_steps: OnSteps | None = None,
) -> dict[str, Any]:
    """A run's first job: the body's drawn traits, its wheel lag and its loop time in a
    short tutor run of the dataset's seed (None when even `MAX_PROBE_STEPS` hold fewer
    than two decisions: the tutor cannot drive it)."""
    row: dict[str, Any] = {"body": body, "data_seed": data_seed, "pace": None}
    with tempfile.TemporaryDirectory(prefix="robotmaze-bodies-") as folder:
        path = Path(folder) / f"family_{body}.xml"
        drawn = robot_family.write_robot(body, ranges, path)
        xml = path.read_text()
        steps = PROBE_STEPS
        while True:
            data, log = dataset.generate(
                path, steps=steps, seed=data_seed, progress=False, on_steps=on_steps
            )
            if len(data.decision_steps) >= 2 or steps >= MAX_PROBE_STEPS:
                break
            steps = min(2 * steps, MAX_PROBE_STEPS)
    if len(data.decision_steps) >= 2:
        row["pace"] = dataclasses.asdict(loop_time.loop_time(data.decision_steps))
    failure = rollout.first_failure(log)
    row["probe_failure"] = None
    if failure is not None:
        row["probe_failure"] = {"failure_step": failure[0], "failure_kind": failure[1]}
        row["probe_failure"].update(place(failure[0], log))
    row["probe_steps"] = steps
    row["traits"] = drawn_traits(drawn)
    row["measured"] = {"wheel_lag_s": wheel_lag_s(xml)}
    return row


def run_steps(probed: Mapping[str, Any], config: EsnConfig, options: Options) -> int:
    """The steps `run_body` counts for a probed run: its tutor steps, as many reservoir
    steps, and the closed loop's budget (its probe's pace)."""
    if probed["pace"] is None:
        return 1
    pace = loop_time.LoopTime(**probed["pace"])
    steps = data_steps(pace, config.train_steps, options.test_loops)
    return 2 * steps + min(pace.budget(options.loops), options.max_closed_loop_steps)


def run_body(
    probed: Mapping[str, Any],
    config: EsnConfig,
    ranges: robot_family.Ranges,
    loops: int,
    test_loops: int,
    max_closed_loop_steps: int,
    on_steps: OnSteps | None = None,
) -> dict[str, Any]:
    """One run (module docstring, steps 2-4) on a probed body: the tutor's verdict on its
    dataset, the ESN's open-loop scores and its verdict in loops."""
    body, data_seed = probed["body"], probed["data_seed"]
    row: dict[str, Any] = {
        "body": body,
        "data_seed": data_seed,
        "traits": probed["traits"],
        "measured": dict(probed["measured"]),
        "probe_steps": probed["probe_steps"],
        "probe_pace": probed["pace"],
    }
    if probed["pace"] is None:
        return {
            **row,
            "data_steps": 0,
            "tutor": {
                "success": False,
                "failure_kind": TOO_FEW_LOOPS,
                "decisions": 0,
                **(probed["probe_failure"] or {}),
            },
            "esn": None,
            "skipped": f"the tutor made fewer than 2 decisions in {probed['probe_steps']} steps",
        }
    started = time.perf_counter()
    steps = data_steps(loop_time.LoopTime(**probed["pace"]), config.train_steps, test_loops)
    with tempfile.TemporaryDirectory(prefix="robotmaze-bodies-") as folder:
        path = Path(folder) / f"family_{body}.xml"
        robot_family.write_robot(body, ranges, path)
        data, tutor_log = dataset.generate(
            path, steps=steps, seed=data_seed, progress=False, on_steps=on_steps
        )
        pace = loop_time.loop_time(data.decision_steps)
        tutor = loop_time.judge(tutor_log, loops, pace)
        generated = time.perf_counter()
        model, result = train(data, config, data_seed, on_steps=on_steps)
        trained = time.perf_counter()
        summary, log = drive_loops(
            model,
            result["extra"]["closed_loop_start"],
            pace,
            loops,
            max_steps=max_closed_loop_steps,
            robot=str(path),
            seed=data_seed,
            on_steps=on_steps,
        )
    verdict = loop_time.judge(log, loops, pace)
    row["measured"].update(
        loop_steps=pace.loop_steps,
        first_decision_step=pace.first_decision_step,
        speed_m_per_step=speed_m_per_step(data.pose),
    )
    return {
        **row,
        "data_steps": steps,
        "tutor": {
            **verdict_row(tutor, tutor_log),
            "decisions": len(data.decision_steps),
            "collisions_in_data": data.metadata["collisions"],
        },
        "esn": {
            **verdict_row(verdict, log),
            "steps": log.steps,
            "decisions": summary["decisions"],
            "open_loop": result["metrics"],
        },
        "timings": {
            "generate_s": generated - started,
            "train_s": trained - generated,
            "closed_loop_s": time.perf_counter() - trained,
        },
    }


# The summary.


def rate(successes: int, runs: int) -> dict[str, Any]:
    """A success count as a results entry, with its Wilson 95% interval."""
    low, high = wilson_interval(successes, runs)
    return {
        "runs": runs,
        "successes": successes,
        "rate": successes / runs if runs else None,
        "wilson_95": [low, high],
    }


def numeric_traits(row: Mapping[str, Any]) -> dict[str, float]:
    """A run's traits as numbers (flags and the chassis shape as 0/1; the caster layout
    as "two_casters"); the sensor angles and the seed left out."""
    traits = row["traits"]
    values: dict[str, float] = {}
    for key, value in traits.items():
        if key in ("seed", "sensor_angles_deg") or value is None:
            continue
        if isinstance(value, bool | int | float):
            values[key] = float(value)
    values["box_chassis"] = float(traits["chassis_shape"] == "box")
    values["two_casters"] = float(traits["caster_layout"] == "front_back")
    for key in MEASURED_TRAITS:
        if row["measured"].get(key) is not None:
            values[key] = float(row["measured"][key])
    return values


def trait_correlations(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per trait, over the runs given (those with an ESN verdict): the point-biserial
    correlation of the trait with the ESN's failure (`r` > 0: larger values fail more),
    its two-sided p-value, and the trait's mean in the failed and the successful runs.

    Why per trait and not a fitted model: about 60 runs against about 25 traits, several
    of them tied to each other (the ctrlrange follows the wheel radius and track), make a
    logistic regression on all of them unstable (perfect separation when failures are
    few or when they are many, coefficients that trade off between correlated traits),
    while one correlation per trait reads directly and flags what to vary next. The two
    runs of a body share its traits, so the p-values are optimistic: a screen, not a test.
    `r` is None where the trait or the outcome does not vary.
    """
    from scipy.stats import pointbiserialr  # Only the summary needs it.

    failed = np.array([not r["esn"]["success"] for r in rows], dtype=float)
    table = [numeric_traits(r) for r in rows]
    names = sorted({name for values in table for name in values})
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        have = [i for i, values in enumerate(table) if name in values]
        x = np.array([table[i][name] for i in have])
        y = failed[have]
        entry: dict[str, Any] = {"runs": len(have), "r": None, "p": None}
        for label, mask in (("mean_failed", y == 1), ("mean_succeeded", y == 0)):
            entry[label] = float(x[mask].mean()) if mask.any() else None
        if len(have) > 2 and np.ptp(x) > 0 and np.ptp(y) > 0:
            result = pointbiserialr(y, x)
            entry["r"], entry["p"] = float(result.statistic), float(result.pvalue)
        out[name] = entry
    return out


def summarize(rows: Sequence[Mapping[str, Any]], options: Options, config: EsnConfig) -> dict:
    """The results JSON: the rates, failures by kind and zone, the traits' correlations
    with failure, and every run."""
    driven = [r for r in rows if r["tutor"]["success"]]
    apart = [r for r in rows if not r["tutor"]["success"]]
    scored = [r for r in driven if r["esn"] is not None]
    failed = [r for r in scored if not r["esn"]["success"]]
    apart_scored = [r for r in apart if r["esn"] is not None]
    return {
        "bodies": options.bodies,
        "data_seeds": [options.seed + i for i in range(options.data_seeds)],
        "loops": options.loops,
        "test_loops": options.test_loops,
        "max_closed_loop_steps": options.max_closed_loop_steps,
        "esn": rate(sum(r["esn"]["success"] for r in scored), len(scored)),
        "tutor": rate(len(driven), len(rows)),
        "tutor_failed": {
            "runs": len(apart),
            "bodies": sorted({r["body"] for r in apart}),
            "esn": rate(sum(r["esn"]["success"] for r in apart_scored), len(apart_scored)),
        },
        "failures_by_kind": dict(collections.Counter(r["esn"]["failure_kind"] for r in failed)),
        "failures_by_zone": dict(collections.Counter(r["esn"]["failure_zone"] for r in failed)),
        "tutor_failures_by_kind": dict(
            collections.Counter(r["tutor"]["failure_kind"] for r in apart)
        ),
        "trait_correlations": trait_correlations(scored),
        "config": config.to_dict(),
        "config_name": options.config,
        "ranges": dataclasses.asdict(
            robot_family.Ranges()
            if options.ranges is None
            else robot_family.ranges_from_toml(options.ranges)
        ),
        "runs": list(rows),
    }


def measure(options: Options) -> tuple[dict[str, Any], list[jobs.Failure]]:
    """Probes every (body, data seed), then runs them (`run_body`) in worker processes;
    returns the results JSON (`summarize`, with timings) and the runs that raised.

    Raises:
      UsageError: on bad options, config or ranges, before any run.
    """
    options = options.checked()
    config = load_config(options.config)
    ranges = (
        robot_family.Ranges()
        if options.ranges is None
        else robot_family.ranges_from_toml(options.ranges)
    )
    workers = jobs.workers_used(options.workers, options.scheduler)
    pairs = [
        (b, options.seed + i) for b in range(options.bodies) for i in range(options.data_seeds)
    ]
    labels = [f"body {b} data seed {s}" for b, s in pairs]
    started = time.perf_counter()
    failures: list[jobs.Failure] = []
    try:
        probed = jobs.run_jobs(
            [functools.partial(probe, b, s, ranges) for b, s in pairs],
            workers=workers,
            scheduler=options.scheduler,
            labels=labels,
            description="probes",
            progress=options.progress,
            steps=[PROBE_STEPS] * len(pairs),
        )
    except jobs.FailedRunsError as error:
        probed, failures = error.completed, list(error.failures)
    probes_done = time.perf_counter()
    try:
        rows = jobs.run_jobs(
            [
                functools.partial(
                    run_body,
                    p,
                    config,
                    ranges,
                    options.loops,
                    options.test_loops,
                    options.max_closed_loop_steps,
                )
                for p in probed
            ],
            workers=workers,
            scheduler=options.scheduler,
            labels=[f"body {p['body']} data seed {p['data_seed']}" for p in probed],
            description="body runs",
            progress=options.progress,
            steps=[run_steps(p, config, options) for p in probed],
        )
    except jobs.FailedRunsError as error:
        rows, failures = error.completed, failures + list(error.failures)
    results = summarize(rows, options, config)
    results["timings"] = {
        "probes_s": probes_done - started,
        "runs_s": time.perf_counter() - probes_done,
        "workers": workers,
    }
    jobs.mark_failures(results, failures)
    return results, failures


# The report.


def _rate_text(entry: Mapping[str, Any]) -> str:
    if not entry["runs"]:
        return "no runs"
    low, high = entry["wilson_95"]
    return (
        f"{entry['successes']} of {entry['runs']} runs ({entry['rate']:.2f}, Wilson 95% "
        f"interval [{low:.3f}, {high:.3f}])"
    )


def _failure_text(row: Mapping[str, Any]) -> str:
    """A verdict row's failure as text: kind, step, zone and x, y (`verdict_row`)."""
    at = "" if row.get("failure_step") is None else f" at {row['failure_step']}"
    if row.get("failure_zone") is None:
        return f"{row['failure_kind']}{at}"
    return (
        f"{row['failure_kind']}{at} in {row['failure_zone']} "
        f"({row['failure_x_m']:.2f}, {row['failure_y_m']:.2f})"
    )


def _number(value: Any, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def markdown(results: Mapping[str, Any]) -> str:
    """The report: the rates, failures by kind and zone, the traits by |r|, every run."""
    apart = results["tutor_failed"]
    kinds = ", ".join(f"{k} {n}" for k, n in sorted(results["failures_by_kind"].items()))
    tutor_kinds = ", ".join(
        f"{k} {n}" for k, n in sorted(results["tutor_failures_by_kind"].items())
    )
    zones = ", ".join(f"{k} {n}" for k, n in sorted(results["failures_by_zone"].items()))
    correlations = sorted(
        results["trait_correlations"].items(),
        key=lambda item: -abs(item[1]["r"]) if item[1]["r"] is not None else 0.0,
    )
    trait_rows = [
        f"| {name} | {_number(c['r'])} | {_number(c['p'])} | {_number(c['mean_failed'])} | "
        f"{_number(c['mean_succeeded'])} | {c['runs']} |"
        for name, c in correlations
    ]
    run_rows = []
    for r in results["runs"]:
        m, esn = r["measured"], r["esn"]
        tutor = "yes" if r["tutor"]["success"] else f"no: {_failure_text(r['tutor'])}"
        if esn is None:
            cells = f"not run ({r['skipped']}) | - | - | -"
        else:
            place = "-" if esn["success"] else _failure_text(esn)
            cells = (
                f"{'yes' if esn['success'] else 'no'} | {esn['loops_completed']} | {place} | "
                f"{esn['open_loop']['r2']:.3f}"
            )
        run_rows.append(
            f"| {r['body']} | {r['data_seed']} | {tutor} | "
            f"{cells} | {_number(m.get('loop_steps'), 4)} | "
            f"{_number(m.get('speed_m_per_step'))} | {_number(m.get('wheel_lag_s'))} |"
        )
    return (
        f"# The default ESN on {results['bodies']} generated bodies\n\n"
        f"Bodies 0..{results['bodies'] - 1} of the body family x data seeds "
        f"{results['data_seeds']}: per run, the body's tutor data (the config's "
        f"{results['config']['train_steps']:,} steps to fit, then {results['test_loops']} of "
        f"its loop times to test), the `{results['config_name']}` ESN trained on it, then "
        f"driving alone for as many steps as the body needs for {results['loops']} loops "
        f"(at most {results['max_closed_loop_steps']:,}). A run succeeds when "
        f"{results['loops']} loops are completed, alternating, with no collision or other "
        "failure before the last one ends (a stall: no stem pass for "
        f"{loop_time.STALL_LOOPS} of the body's loop times). The control is the tutor's "
        "own run, its dataset, judged the same way.\n\n"
        f"The tutor succeeds in {_rate_text(results['tutor'])}. **Over those, the ESN "
        f"succeeds in {_rate_text(results['esn'])}.**\n\n"
        f"Runs where the tutor fails, apart: {apart['runs']} (bodies "
        f"{apart['bodies'] or 'none'}; the tutor's failures: {tutor_kinds or 'none'}); the "
        f"ESN on them: {_rate_text(apart['esn'])}.\n\n"
        f"ESN failures by kind: {kinds or 'none'}. By place: {zones or 'none'}.\n\n"
        "## Traits against failure\n\n"
        "Point-biserial correlation of each trait with the ESN's failure over the runs where "
        "the tutor succeeds (r > 0: larger values fail more). The two runs of a body share "
        "its traits, so the p-values are a screen, not a test.\n\n"
        "| trait | r | p | mean, failed | mean, succeeded | runs |\n|---|---|---|---|---|---|\n"
        + "\n".join(trait_rows)
        + "\n\n## Runs\n\n"
        "| body | data seed | tutor | ESN | loops | first failure | R2 | steps/loop | "
        "m/step | wheel lag [s] |\n|---|---|---|---|---|---|---|---|---|---|\n"
        + "\n".join(run_rows)
        + "\n"
    )


def figure(results: Mapping[str, Any]) -> Figure:
    """Success by trait: one panel per trait (the measured ones, then the most correlated
    drawn ones), the ESN's outcome (1 success, 0 failure, jittered) against the value;
    runs where the tutor failed hollow."""
    correlated = sorted(
        (n for n, c in results["trait_correlations"].items() if c["r"] is not None),
        key=lambda n: -abs(results["trait_correlations"][n]["r"]),
    )
    names = list(MEASURED_TRAITS) + [n for n in correlated if n not in MEASURED_TRAITS]
    names = names[:FIGURE_TRAITS]
    columns = 4
    rows_n = max(1, math.ceil(len(names) / columns))
    fig = Figure(figsize=(3.2 * columns, 2.6 * rows_n), layout="constrained")
    axes = fig.subplots(rows_n, columns, squeeze=False).ravel()
    runs = [r for r in results["runs"] if r["esn"] is not None]
    jitter = np.random.default_rng(0).uniform(-0.08, 0.08, len(runs))  # Display only.
    for ax, name in zip(axes, names, strict=False):
        for r, dy in zip(runs, jitter, strict=True):
            value = numeric_traits(r).get(name)
            if value is None:
                continue
            ok = r["esn"]["success"]
            color = "tab:green" if ok else "tab:red"
            face = color if r["tutor"]["success"] else "none"
            ax.scatter(value, float(ok) + dy, s=18, edgecolors=color, facecolors=face)
        r_value = results["trait_correlations"].get(name, {}).get("r")
        ax.set(
            title=f"{name} (r {_number(r_value, 2)})",
            xlabel=MEASURED_TRAITS.get(name, ""),
            yticks=[0, 1],
            yticklabels=["fails", "succeeds"],
            ylim=(-0.4, 1.4),
        )
        ax.title.set_fontsize(9)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    fig.suptitle("The default ESN on generated bodies: success by trait (hollow: tutor failed)")
    return fig


def write_outputs(results: Mapping[str, Any], out: Path, figure_path: Path) -> None:
    """The results JSON, its markdown report beside it and the figure, published
    together (`files.published_together`)."""
    with published_together():
        write_result(out, dict(results))
        write_report(out.with_suffix(".md"), markdown(results))
        with atomic_path(figure_path, ".png") as tmp:
            figure(results).savefig(tmp, format="png", dpi=FIGURE_DPI)


def check_body_options(options: Options) -> None:
    """UsageError on bad options or config, before any output is checked or work done."""
    options.checked()
    load_config(options.config)
    if options.ranges is not None:
        robot_family.ranges_from_toml(options.ranges)


__all__ = [
    "Options",
    "check_body_options",
    "data_steps",
    "figure",
    "markdown",
    "measure",
    "probe",
    "run_body",
    "summarize",
    "trait_correlations",
    "wheel_lag_s",
    "write_outputs",
    "zone_of",
]
