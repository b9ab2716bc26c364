"""Shared fixtures: headless rendering, and rerun's CLI kept out of the home directory."""

import dataclasses
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

# Property tests draw the same examples on every run (a CI run is then reproducible); set
# HYPOTHESIS_PROFILE=explore to draw new ones when looking for bugs.
settings.register_profile("robotmaze", derandomize=True, database=None)
settings.register_profile("explore", max_examples=2_000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "robotmaze"))

# A small ESN config for end-to-end runs of the CLI and scripts (fast, not the tuned one).
SMALL_ESN_TOML = """
preset = "uncued"
units = 300
train_steps = 2500
warmup = 300
noise_placement = "pre_activation"
"""

# Its cued twin (10 inputs, the winding-free target of `cued_physics`).
SMALL_CUED_ESN_TOML = """
preset = "cued"
units = 300
train_steps = 2500
warmup = 300
noise_placement = "pre_activation"
target = "heading_vector"
"""

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def rerun_env(tmp_path):
    """Environment for running the `rerun` CLI without touching the user's home."""
    env = dict(os.environ)
    for name in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        path = tmp_path / name.lower()
        path.mkdir()
        env[name] = str(path)
    return env


@pytest.fixture(scope="session")
def tutor_data_50k():
    """The experiment-1 tutor dataset (50,000 steps, seed 0): about 15 s to make."""
    from robotmaze.learning import dataset

    data, _ = dataset.generate(steps=50_000, seed=0, progress=False)
    return data


@pytest.fixture(scope="session")
def physics_model_path(tutor_data_50k, tmp_path_factory):
    """A model file (`uncued_physics`, seed 0) that alternates in closed loop."""
    from robotmaze.learning import training
    from robotmaze.reservoir.config import load_config

    model, result = training.train(tutor_data_50k, load_config("uncued_physics"), 0)
    path = tmp_path_factory.mktemp("model") / "model.npz"
    model.save(path, extra=result["extra"])
    return path


@pytest.fixture(scope="session")
def cued_data_50k():
    """The experiment-2 tutor dataset: tutor walls force the random training sequence of
    seed 0 while cues are lit (50,000 steps): about 15 s to make."""
    from robotmaze.experiments import experiment2
    from robotmaze.learning import dataset

    sequence = experiment2.training_sequence(0)
    data, _ = dataset.generate(sequence=sequence, steps=50_000, seed=0, progress=False)
    return data


@pytest.fixture(scope="session")
def cued_model_path(cued_data_50k, tmp_path_factory):
    """A cued model file (`cued_physics`, seed 0): about 20 s to train."""
    from robotmaze.learning import training
    from robotmaze.reservoir.config import load_config

    model, result = training.train(cued_data_50k, load_config("cued_physics"), 0)
    path = tmp_path_factory.mktemp("cued_model") / "cued.npz"
    model.save(path, extra=result["extra"])
    return path


def write_npz_declaring(path: Path, arrays: dict, name: str, shape: tuple[int, ...]) -> None:
    """Writes `arrays` as an .npz whose member `name` only declares `shape` in its header
    (followed by 64 zero bytes): a file that would take that much memory if read blindly."""
    with zipfile.ZipFile(path, "w") as archive:
        for key, array in arrays.items():
            with archive.open(f"{key}.npy", "w") as member:
                if key == name:
                    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
                    np.lib.format.write_array_header_1_0(member, header)
                    member.write(b"\0" * 64)
                else:
                    np.lib.format.write_array(member, array)


# --- Shared by several test files (imported as `from conftest import ...`) -----------------
# The reservoir tests' small ESN and synthetic memory task, and the on-policy tests' weak ESN.

from robotmaze.reservoir.config import EsnConfig, load_config  # noqa: E402 (this block's own)

TRAIN_STEPS = 2000
TEST_STEPS = 1000

# A small reservoir that learns the synthetic task well in well under a second.
SMALL = EsnConfig(
    units=200,
    input_connectivity=0.5,
    rc_connectivity=0.1,
    noise=1e-3,
    spectral_radius=1.2,
    leak_rate=0.1,
    ridge=1e-6,
    warmup=100,
    train_steps=TRAIN_STEPS,
)


def memory_task(steps: int = TRAIN_STEPS + TEST_STEPS, seed: int = 0):
    """Sensor-like inputs and a target that needs memory.

    Inputs: 8 smooth random signals (AR(1), time constant 20 steps) around 0.5, clipped
    to [0, 1] like rangefinder values, plus a little white noise. Target: a leaky integral
    (time constant 20 steps) of input 0 minus input 7, so the current inputs alone do not
    determine it.
    """
    rng = np.random.default_rng(seed)
    kicks = rng.standard_normal((steps, 8))
    raw = np.zeros((steps, 8))
    for t in range(1, steps):
        raw[t] = 0.95 * raw[t - 1] + 0.1 * kicks[t]
    inputs = np.clip(0.5 + raw, 0.0, 1.0) + 0.01 * rng.standard_normal((steps, 8))
    target = np.zeros(steps)
    for t in range(1, steps):
        target[t] = 0.95 * target[t - 1] + 0.05 * (inputs[t, 0] - inputs[t, 7])
    return inputs, target


def fitted(task, config: EsnConfig = SMALL, seed: int = 1):
    """An `Esn` of `config` and `seed` fitted on `task` (inputs, target)."""
    from robotmaze.reservoir.network import Esn

    inputs, target = task
    return Esn(config, seed).fit(inputs, target)


# A deliberately weak ESN: 500 units on 7000 tutor steps (uncued_dagger's leak and target).
WEAK = dataclasses.replace(
    load_config("uncued_dagger"),
    units=500,
    train_steps=7000,
    warmup=300,
    dagger_rounds=3,
    dagger_steps=2000,
)
CLOSED_LOOP_STEPS = 1500


def steps_driven(model, result) -> int:
    """Steps the ESN drives alone from where training ended before its first failure."""
    from robotmaze.control.esn_policy import drive_alone
    from robotmaze.control.rollout import first_failure

    _, log = drive_alone(model, CLOSED_LOOP_STEPS, start=result["extra"]["closed_loop_start"])
    failure = first_failure(log)
    return CLOSED_LOOP_STEPS if failure is None else failure[0]


def slow_log(loop_steps: int, loops: int):
    """A made-up run of a slow body: a stem pass then a decision every `loop_steps`."""
    from robotmaze.world.trajectory import Event, Trajectory

    log = Trajectory.empty(loop_steps * (loops + 1))
    log.events = []
    for k in range(loops + 1):
        log.events.append(Event(k * loop_steps + 10, "stem_pass"))
        if k < loops:
            log.events.append(Event(k * loop_steps + 60, "decision", "LR"[k % 2]))
    return log
