"""Time the hot loops against their floors, on this machine.

    python scripts/benchmark.py [--steps 2000] [--fit-steps 50000] [--out results/benchmark.json]

Rows (microseconds per control step unless said otherwise):
  physics        `env.step` (10 substeps + the task's observation) vs 10 raw `mujoco.mj_step`
  reservoir      `Esn.step` (1400 units, paper preset) vs a bare scipy CSR `W @ x` + `Win @ u`
  closed loop    ESN policy + `env.step` vs the sum of the two floors
  logging        writing a rollout's .rrd (columns) per step, for a `--steps` rollout
  recording      the same with the 3D scene (body recorder included) against the rollout,
                 with the bytes per 1000 steps with and without it (`recording.cost`)
  fit            `Esn.fit` on `--fit-steps` steps (seconds) vs the reservoir run alone
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _per_step_us(fn, steps: int, repeats: int = 3) -> float:
    """Best of `repeats` of the mean time per call of fn(i) over `steps` calls [us]."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for i in range(steps):
            fn(i)
        best = min(best, (time.perf_counter() - start) / steps)
    return best * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--fit-steps", type=int, default=50_000)
    parser.add_argument("--out", type=Path, default=Path("results/benchmark.json"))
    args = parser.parse_args()

    import mujoco
    from scipy import sparse

    import robotmaze
    from robotmaze.control import rollout
    from robotmaze.control.esn_policy import EsnPolicy
    from robotmaze.control.tutor import BraitenbergTutor
    from robotmaze.files import write_json
    from robotmaze.recording import cost
    from robotmaze.recording import rollout_log as recording
    from robotmaze.reservoir.config import load_config
    from robotmaze.reservoir.network import Esn
    from robotmaze.world.task import CONTROL_TIMESTEP_S, PHYSICS_TIMESTEP_S

    rows: dict[str, dict[str, float]] = {}
    substeps = round(CONTROL_TIMESTEP_S / PHYSICS_TIMESTEP_S)
    rng = np.random.default_rng(0)

    # Physics: the task's step against raw MuJoCo.
    env = robotmaze.load(time_limit=float("inf"))
    env.reset()
    model, data = env.physics.model.ptr, env.physics.data.ptr
    action = np.array([10.0, 10.0])

    def raw(_):
        for _ in range(substeps):
            mujoco.mj_step(model, data)

    floor = _per_step_us(raw, args.steps)
    env.reset()
    rows["physics"] = {"ours_us": _per_step_us(lambda _: env.step(action), args.steps),
                       "floor_us": floor}  # fmt: skip

    # Reservoir: Esn.step against a bare sparse matvec of the same matrices.
    config = load_config("uncued")
    inputs = rng.uniform(0, 1, (args.fit_steps, config.n_inputs))
    targets = np.cumsum(inputs[:, 0] - inputs[:, 7]) * 0.01
    fit_config = dataclasses.replace(config, train_steps=min(args.fit_steps, config.train_steps))
    net = Esn(fit_config, 0).fit(inputs, targets)
    w = sparse.csr_array(net.W)
    win, x = net.Win, np.zeros(config.units)

    def bare(i):
        nonlocal x
        x = np.tanh(w @ x + win @ inputs[i])

    rows["reservoir"] = {
        "ours_us": _per_step_us(lambda i: net.step(inputs[i]), args.steps),
        "floor_us": _per_step_us(bare, args.steps),
    }

    # Closed loop: the ESN driving the robot.
    env = robotmaze.load(time_limit=float("inf"))
    policy = EsnPolicy(net, env.task.robot, CONTROL_TIMESTEP_S)
    timestep = env.reset()

    def closed(_):
        nonlocal timestep
        timestep = env.step(policy(timestep.observation))

    rows["closed_loop"] = {
        "ours_us": _per_step_us(closed, args.steps),
        "floor_us": rows["physics"]["floor_us"] + rows["reservoir"]["floor_us"],
    }

    # Logging: a tutor rollout written to .rrd in columns, against the rollout itself.
    env = robotmaze.load(tutor_walls=True, time_limit=float("inf"))
    tutor = BraitenbergTutor(env.task.robot, CONTROL_TIMESTEP_S)
    start = time.perf_counter()
    log = rollout.run(env, tutor, args.steps, progress=False)
    simulated = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        recording.write_rollout(Path(tmp) / "bench.rrd", env.task.layout, log)
        written = time.perf_counter() - start
    rows["logging"] = {"ours_us": written / args.steps * 1e6,
                       "rollout_us": simulated / args.steps * 1e6}  # fmt: skip

    # Recording: with and without the 3D scene, sizes and time against the rollout.
    measured = cost.measure(args.steps)
    rows["recording"] = {
        "ours_us": measured["write_3d_us"] + measured["recorder_us"],
        "rollout_us": measured["rollout_us"],
        **{k: v for k, v in measured.items() if k != "rollout_us"},
    }

    # Fit: a full-length fit against running the reservoir alone over the same steps.
    long_config = dataclasses.replace(config, train_steps=args.fit_steps)
    start = time.perf_counter()
    Esn(long_config, 1).fit(inputs, targets)
    fit_s = time.perf_counter() - start
    probe = Esn(long_config, 1)
    start = time.perf_counter()
    probe.reservoir.run(inputs)
    run_s = time.perf_counter() - start
    rows["fit"] = {"ours_s": fit_s, "reservoir_run_s": run_s, "steps": args.fit_steps}

    for name, row in rows.items():
        ours = row.get("ours_us", row.get("ours_s"))
        ref = row.get("floor_us", row.get("rollout_us", row.get("reservoir_run_s")))
        row["ratio"] = ours / ref
        unit = "s" if "ours_s" in row else "us"
        print(f"{name:12s} {ours:10.1f} {unit}  vs {ref:10.1f} {unit}  ({row['ratio']:.2f}x)")
    write_json(args.out, rows)
    print(json.dumps({"written": str(args.out)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
