"""Perturbations change what they say they change, and nothing else."""

import subprocess
import sys

import numpy as np
import pytest

import robotmaze
from robotmaze.errors import UsageError
from robotmaze.world import variations


def _env(perturb=None, seed=0):
    env = robotmaze.load(seed=seed, perturb=perturb, time_limit=float("inf"))
    env.reset()
    return env


def test_friction_and_mass_scale_the_robot_only():
    plain, changed = _env(), _env("friction=0.5,mass=1.5")
    wiring = plain.physics.wiring
    geoms, bodies = wiring.robot_geom, wiring.robot_body
    m0, m1 = plain.physics.model.ptr, changed.physics.model.ptr
    np.testing.assert_allclose(m1.geom_friction[geoms], 0.5 * m0.geom_friction[geoms])
    np.testing.assert_array_equal(m1.geom_friction[~geoms], m0.geom_friction[~geoms])
    np.testing.assert_allclose(m1.body_mass[bodies], 1.5 * m0.body_mass[bodies])
    np.testing.assert_allclose(m1.body_inertia[bodies], 1.5 * m0.body_inertia[bodies])
    assert m1.body_mass[~bodies].sum() == m0.body_mass[~bodies].sum()


def test_sensor_angle_turns_the_rays():
    plain, turned = _env(), _env("sensor_angle_deg=3")
    _, d0 = plain.physics.rays()
    _, d1 = turned.physics.rays()
    change = np.degrees(np.arctan2(d1[:, 1], d1[:, 0]) - np.arctan2(d0[:, 1], d0[:, 0]))
    np.testing.assert_allclose(change, 3.0, atol=1e-6)


def test_sensor_noise_is_seeded_and_bounded():
    def ranges(seed):
        env = _env("sensor_noise=0.05", seed=seed)
        return np.array([env.step(np.array([10.0, 10.0])).observation["ranges"]
                         for _ in range(20)])  # fmt: skip

    a, b, c = ranges(1), ranges(1), ranges(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all((a >= 0) & (a <= 1))
    plain = _env()
    clean = np.array([plain.step(np.array([10.0, 10.0])).observation["ranges"] for _ in range(20)])
    assert 0.01 < np.abs(a - clean)[clean < 0.9].std() < 0.1


def test_wheel_gain_scales_the_controls():
    env = _env("wheel_gain=0.9")
    env.step(np.array([10.0, -20.0]))
    np.testing.assert_allclose(env.physics.data.ctrl, [9.0, -18.0])


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("frction=0.5", "unknown perturbation 'frction'"),
        ("mass", "needs a number"),
        ("mass=heavy", "needs a number"),
        ("wheel_gain=0", r"must be in \[0.01, 100\]"),
        ("sensor_noise=-0.1", r"must be in \[0, 1\]"),
        ("mass=1e-6", r"must be in \[0.01, 100\]"),
        ("friction=1e300", r"must be in \[0.01, 100\]"),
        ("mass=nan", "needs a number"),
        ("mass=inf", "needs a number"),
        ("mass=1.5,mass=2", "given twice"),
        ("mass=1.5, mass =2", "given twice"),
    ],
)
def test_bad_specs_are_refused(spec, message):
    with pytest.raises(UsageError, match=message):
        variations.parse(spec)


def test_cli_reports_bad_perturbations(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "rollout", "--steps", "5", "--perturb", "mass=0"],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 2 and "must be in [0.01, 100]" in result.stderr
    assert "Traceback" not in result.stderr
