"""Time the hot loops against their floors, each ratio measured in the same run, on this machine.

    python scripts/benchmark.py [--steps 2000] [--passes 3] [--fit-steps 45000]
                                [--recording-steps 10000] [--dtype float64] [--also-float32]
                                [--study results/study_full_plain.json]
                                [--study-before results/study_full_before.json]
                                [--startup-repeats 3] [--memory-steps 20000,200000]
                                [--only ROW,ROW] [--skip ROW,ROW]
                                [--out results/benchmark.json]

Rows (microseconds per control step unless said otherwise; target = the issue's ratio):
  physics      `env.step` vs its 10 raw `mujoco.mj_step` substeps              (<= 1.2x)
  reservoir    `Esn.step` vs a bare NumPy/SciPy leaky step, same W, same dtype (information)
  closed_loop  ESN policy + `env.step` vs raw substeps + bare reservoir step     (<= 1.15x)
  fit          `Esn.fit` on `--fit-steps` steps vs a bare reservoir run + the
               ridge sums F^T F, F^T y and one symmetric solve [CPU s: a long
               run's wall time on a shared machine is mostly the others'; wall
               times are kept too]                                             (<= 1.1x)
  training     `training.train` with the default uncued preset (`uncued_blend`) vs plain
               cloning (`uncued_physics`) on the same tutor dataset [CPU s]    (<= 3x)
  recording    writing a `--recording-steps` tutor rollout's .rrd, as a fraction of the
               rollout (`scripts/recording_cost.py`: 2D, and 3D scene with its
               recorder; `robotmaze rollout`'s default length)                  (<= 5%)
  study        the wall time of the `robotmaze study` report `--study` against the floor
               of its work on its workers (`study_work`: every reservoir step at the bare
               step, every physics step at the raw substeps, one ridge solve per ESN,
               from this run's floors), and against the report `--study-before` (the
               same study before the speed work) [s]      (<= 0.5 of before, `vs_before`)
  startup      wall time of `robotmaze --help` and of `robotmaze check-robot heavy` in a
               fresh process, against `python -c "import mujoco"` (best of
               `--startup-repeats`) [s]                        (<= 0.5 s and <= 2 s, idle)
  memory       peak RSS of `robotmaze rollout` (tutor, with its recording) of the two
               `--memory-steps` lengths, each in its own process; ratio = long / short
               [MB]                                                             (<= 1.5x)

`--only startup,memory` runs only the rows named (physics, closed_loop (with reservoir),
fit, training, recording, study, startup, memory) and `--skip memory` all but those named
(the memory row's long rollout takes minutes); either writes a file only if `--out` is
given.

Floors are measured on the very states ours runs on: before each control step the MuJoCo data
is copied to a twin, which takes the raw substeps with the same controls, and the bare
reservoir advances its own state on the same inputs. Every pass replays the same
deterministic run (reset, same seed, the ESN restored), and each step keeps its fastest pass,
which filters out the other processes of a shared machine; ratios are of those sums.
The closed loop uses the `uncued_physics` preset (the ESN that drives the robot alone).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from scipy import linalg, sparse

import robotmaze
from robotmaze.control.esn_policy import EsnPolicy
from robotmaze.control.tutor import BraitenbergTutor
from robotmaze.files import write_result
from robotmaze.learning import dataset, training
from robotmaze.reservoir.config import DEFAULT_UNCUED_PRESET, PAPER_UNCUED_PRESET, load_config
from robotmaze.reservoir.network import Esn
from robotmaze.reservoir.update import DTYPES
from robotmaze.world.task import CONTROL_TIMESTEP_S, PHYSICS_TIMESTEP_S

sys.path.insert(0, str(Path(__file__).resolve().parent))  # recording_cost.py is beside this.
import recording_cost as cost

SUBSTEPS = round(CONTROL_TIMESTEP_S / PHYSICS_TIMESTEP_S)
TARGETS = {"physics": 1.2, "closed_loop": 1.15, "fit": 1.1, "training": 3.0, "recording": 0.05,
           "study": None, "memory": 1.5}  # fmt: skip
ROWS = ("physics", "closed_loop", "fit", "training", "recording", "study", "startup", "memory")
# Start-up targets on an idle machine [s]: the parser alone, and a command that compiles a robot.
HELP_TARGET_S = 0.5
CHECK_ROBOT_TARGET_S = 2.0
KIB = 1024  # Linux reports ru_maxrss in KiB.
STUDY_TARGET = 0.5  # Of the wall time of the same study before the speed work.
PRESET = "uncued_physics"


class Twin:
    """Raw MuJoCo substeps on a copy of an environment's data: the physics floor."""

    def __init__(self, env) -> None:
        self.model, self.data = env.physics.model.ptr, env.physics.data.ptr
        self.twin = mujoco.MjData(self.model)
        self.actuators = env.physics.wiring.actuators
        self.gain = env.task.perturbations.wheel_gain

    def time(self, action: np.ndarray) -> float:
        """Seconds for the substeps from the current state with `action`'s controls."""
        mujoco.mj_copyData(self.twin, self.model, self.data)
        self.twin.ctrl[self.actuators] = self.gain * action
        model, twin = self.model, self.twin
        start = time.perf_counter()
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, twin)
        return time.perf_counter() - start


class BareReservoir:
    """x = (1 - lr) x + lr tanh(W x + Win u) in plain NumPy/SciPy: the reservoir floor."""

    def __init__(self, esn: Esn) -> None:
        dtype = DTYPES[esn.config.dtype]
        self.w = sparse.csr_array(esn.W, dtype=dtype)
        self.win = np.asarray(esn.Win, dtype=dtype)
        self.lr = esn.config.leak_rate
        self.x = np.zeros(esn.config.units, dtype=dtype)
        self.dtype = dtype

    def step(self, u: np.ndarray) -> None:
        self.x = (1 - self.lr) * self.x + self.lr * np.tanh(self.w @ self.x + self.win @ u)

    def time(self, u: np.ndarray) -> float:
        u = u.astype(self.dtype)
        start = time.perf_counter()
        self.step(u)
        return time.perf_counter() - start

    def run(self, inputs: np.ndarray) -> np.ndarray:
        states = np.empty((len(inputs), len(self.x)))
        for t, u in enumerate(inputs.astype(self.dtype)):
            self.step(u)
            states[t] = self.x
        return states


def _row(ours: np.ndarray, floor: np.ndarray, unit: float = 1e6) -> dict[str, float]:
    """Per-step fastest passes (passes, steps) -> mean ours, floor [us] and their ratio."""
    mine, base = ours.min(axis=0).mean() * unit, floor.min(axis=0).mean() * unit
    return {"ours_us": mine, "floor_us": base, "ratio": mine / base}


def trained_esn(dtype: str = "float64") -> tuple[Esn, tuple[float, float, float]]:
    """A `PRESET` ESN fitted on a short tutor run (its fit is not what is timed here), and
    the pose where its training ended, where its closed loop starts."""
    env = robotmaze.load(tutor_walls=True, time_limit=float("inf"))
    log = robotmaze.run(env, BraitenbergTutor.for_env(env), 3000, progress=False)
    config = dataclasses.replace(load_config(PRESET), train_steps=2900, warmup=200, dtype=dtype)
    esn = Esn(config, 0).fit(log.ranges, log.heading_command)
    return esn, tuple(float(v) for v in log.pose[config.train_steps])


def physics_row(steps: int, passes: int) -> dict[str, float]:
    """`env.step` driven by the tutor (no tutor walls) against its raw substeps."""
    env = robotmaze.load(time_limit=float("inf"))
    twin = Twin(env)
    ours, floor = np.zeros((passes, steps)), np.zeros((passes, steps))
    for p in range(passes):
        tutor = BraitenbergTutor.for_env(env)
        timestep = env.reset()
        tutor.reset(timestep.observation)
        for t in range(steps):
            action = tutor(timestep.observation)
            floor[p, t] = twin.time(action)
            start = time.perf_counter()
            timestep = env.step(action)
            ours[p, t] = time.perf_counter() - start
    return _row(ours, floor)


def closed_loop_rows(steps: int, passes: int, dtype: str) -> dict[str, dict[str, float]]:
    """The ESN driving the robot: policy + `env.step` against raw substeps + bare step;
    and `Esn.step` alone against the bare step."""
    esn, start_pose = trained_esn(dtype)
    checkpoint = esn.checkpoint()
    env = robotmaze.load(time_limit=float("inf"), start=start_pose)
    policy = EsnPolicy(esn, env.task.robot, CONTROL_TIMESTEP_S)
    twin, bare = Twin(env), BareReservoir(esn)
    shape = (passes, steps)
    ours, floor_physics, floor_reservoir, ours_step = (np.zeros(shape) for _ in range(4))
    for p in range(passes):
        esn.restore(checkpoint)
        timestep = env.reset()
        policy.reset(timestep.observation)
        for t in range(steps):
            obs = timestep.observation
            floor_reservoir[p, t] = bare.time(policy.inputs(obs))
            start = time.perf_counter()
            action = policy(obs)
            middle = time.perf_counter()
            floor_physics[p, t] = twin.time(action)
            resumed = time.perf_counter()
            timestep = env.step(action)
            ours[p, t] = middle - start + time.perf_counter() - resumed
            ours_step[p, t] = middle - start
    inputs = np.array([policy.inputs(timestep.observation)] * steps)
    step_only = np.zeros(shape)
    for p in range(passes):
        for t in range(steps):
            start = time.perf_counter()
            esn.step(inputs[t])
            step_only[p, t] = time.perf_counter() - start
    return {
        "reservoir": _row(step_only, floor_reservoir),
        "closed_loop": _row(ours, floor_physics + floor_reservoir),
    }


def fit_row(fit_steps: int, repeats: int, dtype: str) -> dict[str, float]:
    """`Esn.fit` against a bare run over the same W plus the ridge sums and solve [s]."""
    config = dataclasses.replace(load_config(PRESET), train_steps=fit_steps, dtype=dtype)
    rng = np.random.default_rng(0)
    inputs = rng.uniform(0, 1, (fit_steps, config.n_inputs))
    targets = np.cumsum(inputs[:, 0] - inputs[:, 7]) * 0.01
    ours, floor, ours_wall, floor_wall, ridge = [], [], [], [], []
    for _ in range(repeats):
        bare = BareReservoir(Esn(config, 1))
        start, wall = time.process_time(), time.perf_counter()
        f = bare.run(inputs)[config.warmup :]
        solve = time.process_time()
        y = targets[config.warmup :, None]
        mean_f, mean_y = f.mean(axis=0), y.mean(axis=0)
        a = f.T @ f - len(f) * np.outer(mean_f, mean_f)
        b = f.T @ y - len(f) * np.outer(mean_f, mean_y)
        linalg.solve(a + config.ridge * np.eye(len(a)), b, assume_a="sym")
        floor.append(time.process_time() - start)
        ridge.append(time.process_time() - solve)
        floor_wall.append(time.perf_counter() - wall)
        del f, a
        esn = Esn(config, 1)
        start, wall = time.process_time(), time.perf_counter()
        esn.fit(inputs, targets)
        ours.append(time.process_time() - start)
        ours_wall.append(time.perf_counter() - wall)
        del esn
    return {"ours_s": min(ours), "floor_s": min(floor), "ratio": min(ours) / min(floor),
            "ours_wall_s": min(ours_wall), "floor_wall_s": min(floor_wall),
            "ridge_s": min(ridge), "steps": fit_steps}  # fmt: skip


def training_row(fit_steps: int) -> dict[str, float]:
    """Training by the default uncued preset against plain cloning, on one tutor dataset of
    `fit_steps` + 5000 steps (both presets' `train_steps` set to `fit_steps`) [CPU s]."""
    data, _ = dataset.generate(steps=fit_steps + 5000, seed=0, progress=False)
    seconds = {}
    for name in (DEFAULT_UNCUED_PRESET, PAPER_UNCUED_PRESET):
        config = dataclasses.replace(load_config(name), train_steps=fit_steps)
        start = time.process_time()
        training.train(data, config, 0)
        seconds[name] = time.process_time() - start
    ours, plain = seconds[DEFAULT_UNCUED_PRESET], seconds[PAPER_UNCUED_PRESET]
    return {"ours_s": ours, "floor_s": plain, "ratio": ours / plain,
            "preset": DEFAULT_UNCUED_PRESET, "plain_preset": PAPER_UNCUED_PRESET}  # fmt: skip


def recording_row(steps: int) -> dict[str, float]:
    """`recording_cost.measure`: the 3D fraction is the ratio (the larger)."""
    measured = cost.measure(steps)
    return {**measured, "ratio": measured["fraction_3d"]}


def study_work(report: dict) -> dict[str, float]:
    """What a study report's runs had to compute, each distinct step once: reservoir steps
    (each ESN's training and open-loop test over its dataset, one closed loop per uncued
    ESN, one per sequence per cued ESN, the analysis), physics control steps (the tutor
    datasets, the closed loops, the analysis) and ridge solves (one per ESN)."""
    size = report["size"]
    e1, e2 = report["experiment1"], report["experiment2"]
    closed = size["closed_loop_steps"]
    uncued = [e1]
    if "experiment1_paper" in report and report["experiment1_paper"]["config"] != e1["config"]:
        uncued.append(report["experiment1_paper"])
    n_uncued = sum(e["closed_loop"]["runs"] for e in uncued)
    n_cued = len(e2["seeds"])
    sequences = len(e2["sequences"])
    datasets = e1["data"]["steps"] + e2["data"]["cued"]["steps"]
    analysis = report["analysis"]["steps"]
    reservoir = (
        sum(e["closed_loop"]["runs"] * (e["data"]["steps"] + closed) for e in uncued)
        + n_cued * (e2["data"]["cued"]["steps"] + sequences * closed)
        + analysis
    )
    physics = datasets + n_uncued * closed + n_cued * sequences * closed + analysis
    solves = n_uncued + n_cued
    return {"reservoir_steps": reservoir, "physics_steps": physics, "ridge_solves": solves}


def study_row(path: Path, before: Path, rows: dict[str, dict[str, float]]) -> dict[str, float]:
    """The study report at `path`: its wall time against the floor of its work (`study_work`
    at this run's floors, shared by its workers) and against the report `before`."""
    report, earlier = (json.loads(p.read_text()) for p in (path, before))
    work = study_work(report)
    workers = report.get("workers", 2)  # Reports before "workers" was kept: the default, 2.
    floor_cpu = (
        work["reservoir_steps"] * rows["reservoir"]["floor_us"] * 1e-6
        + work["physics_steps"] * rows["physics"]["floor_us"] * 1e-6
        + work["ridge_solves"] * rows["fit"]["ridge_s"]
    )
    ours, then = report["timings"]["total_s"], earlier["timings"]["total_s"]
    return {"ours_s": ours, "floor_s": floor_cpu / workers, "ratio": ours * workers / floor_cpu,
            "before_s": then, "vs_before": ours / then, "vs_before_target": STUDY_TARGET,
            "workers": workers, "report": str(path), "before": str(before),
            **work}  # fmt: skip


def _wall_s(command: list[str], repeats: int) -> float:
    """The fastest of `repeats` wall times of `command` in a fresh process [s] (it must
    succeed; its output is dropped)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - start)
    return best


def startup_rows(repeats: int) -> dict[str, dict[str, float]]:
    """`robotmaze --help` and `robotmaze check-robot heavy` against `import mujoco` [s]."""
    python = sys.executable
    script = Path(python).with_name("robotmaze")  # The console script, as a user runs it.
    command = [str(script)] if script.is_file() else [python, "-m", "robotmaze"]
    floor = _wall_s([python, "-c", "import mujoco"], repeats)
    rows = {}
    for name, words, target in (
        ("startup_help", ["--help"], HELP_TARGET_S),
        ("startup_check_robot", ["check-robot", "heavy"], CHECK_ROBOT_TARGET_S),
    ):
        ours = _wall_s([*command, *words], repeats)
        rows[name] = {"ours_s": ours, "floor_s": floor, "ratio": ours / floor,
                      "target_s": target, "command": f"robotmaze {' '.join(words)}",
                      "floor_command": 'python -c "import mujoco"'}  # fmt: skip
    return rows


# Run by `peak_rss_mb` in a small Python of its own: Linux carries a process's peak RSS
# over fork and exec into the child's, so measured straight from this (large) process every
# child would report at least this process's own peak.
_LAUNCHER = """
import os, subprocess, sys
child = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
_, status, usage = os.wait4(child.pid, 0)
sys.stderr.write(child.stderr.read().decode(errors="replace"))
print(usage.ru_maxrss)
sys.exit(os.waitstatus_to_exitcode(status))
"""


def peak_rss_mb(command: list[str]) -> float:
    """The peak resident memory of `command` run in its own process [MB] (it must succeed).

    The command is started by a small launcher process, whose own peak (tens of MB) is
    what the command's peak is measured from, not this benchmark's."""
    done = subprocess.run([sys.executable, "-c", _LAUNCHER, *command], capture_output=True)
    if done.returncode != 0:
        error = done.stderr.decode(errors="replace")
        raise RuntimeError(f"{' '.join(command)} failed ({done.returncode}): {error[-500:]}")
    return int(done.stdout.decode().split()[-1]) * KIB / 1e6


def memory_row(lengths: tuple[int, int]) -> dict[str, float]:
    """Peak RSS of a short and a long tutor rollout with its recording (`robotmaze rollout`,
    each in its own process) [MB]; ratio = long / short."""
    peaks = {}
    with tempfile.TemporaryDirectory(prefix="benchmark-memory-") as tmp:
        for steps in lengths:
            rrd = Path(tmp) / f"r{steps}.rrd"
            command = [sys.executable, "-m", "robotmaze", "rollout", "--steps", str(steps),
                       "--rrd", str(rrd), "--quiet"]  # fmt: skip
            peaks[steps] = (peak_rss_mb(command), rrd.stat().st_size / 1e6)
    (short, (short_mb, short_file)), (long, (long_mb, long_file)) = sorted(peaks.items())
    return {"ours_s": long_mb, "floor_s": short_mb, "ratio": long_mb / short_mb,
            "short_steps": short, "long_steps": long, "short_peak_mb": short_mb,
            "long_peak_mb": long_mb, "short_file_mb": short_file,
            "long_file_mb": long_file}  # fmt: skip


def _lengths(text: str) -> tuple[int, int]:
    """`SHORT,LONG` step counts."""
    short, long = (int(word) for word in text.split(","))
    return short, long


def _print(name: str, row: dict) -> None:
    if name == "memory":
        print(f"{name:20s} {row['long_peak_mb']:10.1f} MB vs {row['short_peak_mb']:10.1f} MB  "
              f"({row['ratio']:.3f}x: {row['long_steps']:,} vs {row['short_steps']:,} steps) "
              f"target <= {row['target']}")  # fmt: skip
        return
    if "target_s" in row:
        print(f"{name:20s} {row['ours_s']:10.2f} s  vs {row['floor_s']:10.2f} s   "
              f"({row['ratio']:.3f}x of import mujoco) target <= {row['target_s']} s")  # fmt: skip
        return
    ours = row.get("ours_us", row.get("ours_s", row.get("write_3d_us")))
    ref = row.get("floor_us", row.get("floor_s", row.get("rollout_us")))
    unit = "s" if "ours_s" in row else "us"
    target = f"target <= {row['target']}" if row["target"] else ""
    print(f"{name:20s} {ours:10.2f} {unit} vs {ref:10.2f} {unit}  "
          f"({row['ratio']:.3f}x) {target}")  # fmt: skip
    if "vs_before" in row:
        print(f"{'':20s} {row['vs_before']:.3f}x of {row['before_s']:.0f} s before  "
              f"target <= {row['vs_before_target']}")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument("--fit-steps", type=int, default=45_000)
    parser.add_argument(
        "--recording-steps",
        type=int,
        default=10_000,
        help="length of the recorded rollout: `robotmaze rollout`'s default, "
        "since a file's fixed cost (the static scene) is paid once per file",
    )
    parser.add_argument("--fit-repeats", type=int, default=1)
    parser.add_argument("--dtype", choices=sorted(DTYPES), default="float64")
    parser.add_argument("--also-float32", action="store_true",
                        help="add the reservoir, closed-loop and fit rows in float32")  # fmt: skip
    parser.add_argument("--study", type=Path, default=Path("results/study_full_plain.json"),
                        help="study report whose wall time is compared with its floor "
                        "(skipped if absent)")  # fmt: skip
    parser.add_argument("--study-before", type=Path,
                        default=Path("results/study_full_before.json"),
                        help="the same study's report before the speed work")  # fmt: skip
    parser.add_argument("--startup-repeats", type=int, default=3)
    parser.add_argument("--memory-steps", type=_lengths, default=(20_000, 200_000),
                        metavar="SHORT,LONG", help="the memory row's rollout lengths")  # fmt: skip
    parser.add_argument("--only", type=lambda text: text.split(","), default=list(ROWS),
                        help=f"the rows to run, of {','.join(ROWS)} (default: all)")  # fmt: skip
    parser.add_argument("--skip", type=lambda text: text.split(","), default=[],
                        help="rows not to run (memory: its long run takes minutes)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=None,
                        help="results JSON (default results/benchmark.json; with --only or "
                        "--skip, none unless given)")  # fmt: skip
    args = parser.parse_args()
    for flag, names in (("--only", args.only), ("--skip", args.skip)):
        unknown = sorted(set(names) - set(ROWS))
        if unknown:
            parser.error(f"{flag}: unknown rows {', '.join(unknown)}; "
                         f"choose from {', '.join(ROWS)}")  # fmt: skip
    only = set(args.only) - set(args.skip)
    out = args.out
    if out is None and only == set(ROWS):
        out = Path("results/benchmark.json")

    rows: dict[str, dict[str, float]] = {}
    if "physics" in only:
        rows["physics"] = physics_row(args.steps, args.passes)
    if "closed_loop" in only:
        rows.update(closed_loop_rows(args.steps, args.passes, args.dtype))
    if "fit" in only:
        rows["fit"] = fit_row(args.fit_steps, args.fit_repeats, args.dtype)
    if args.also_float32 and args.dtype != "float32" and {"closed_loop", "fit"} <= only:
        single = closed_loop_rows(args.steps, args.passes, "float32")
        single["fit"] = fit_row(args.fit_steps, args.fit_repeats, "float32")
        rows.update({f"{name}_float32": row for name, row in single.items()})
    if "training" in only:
        rows["training"] = training_row(args.fit_steps)
    if "recording" in only:
        rows["recording"] = recording_row(args.recording_steps)
    needed = {"physics", "reservoir", "fit"}  # The study's floor is made of these rows.
    study = args.study.is_file() and args.study_before.is_file()
    if "study" in only and needed <= set(rows) and study:
        rows["study"] = study_row(args.study, args.study_before, rows)
    if "startup" in only:
        rows.update(startup_rows(args.startup_repeats))
    if "memory" in only:
        rows["memory"] = memory_row(args.memory_steps)
    for name, row in rows.items():
        row["target"] = TARGETS.get(name.removesuffix("_float32"))
        _print(name, row)
    rows["setup"] = {
        "steps": args.steps,
        "passes": args.passes,
        "dtype": args.dtype,
        "preset": PRESET,
        "fit_steps": args.fit_steps,
        "recording_steps": args.recording_steps,
        "startup_repeats": args.startup_repeats,
        "memory_steps": list(args.memory_steps),
        "rows": sorted(only),
    }
    if out is not None:
        write_result(out, rows)
        print(json.dumps({"written": str(out)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
