"""The dm-control task: the dm_env contract, specs, and what the observations mean."""

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

import robotmaze
from robotmaze.control.tutor import BraitenbergTutor
from robotmaze.world import task
from robotmaze.world.maze import TUTOR_WALLS


class ContractTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env's own interface checks (specs, reset/step/last) on a short episode."""

    def make_object_under_test(self):
        return robotmaze.load(seed=0, time_limit=2.0)


def test_specs():
    env = robotmaze.load()
    spec = env.action_spec()
    assert spec.shape == (2,)
    np.testing.assert_array_equal(spec.minimum, [-30, -30])
    np.testing.assert_array_equal(spec.maximum, [30, 30])
    obs_spec = env.observation_spec()
    assert list(obs_spec)[:4] == ["ranges", "tutor_ranges", "pose", "cues"]
    assert obs_spec["ranges"].shape == (8,)
    assert obs_spec["pose"].shape == (3,)
    assert obs_spec["cues"].shape == (2,)
    assert env.control_timestep() == task.CONTROL_TIMESTEP_S
    assert env.physics.timestep() == task.PHYSICS_TIMESTEP_S


def test_initial_observation_in_the_stem():
    env = robotmaze.load()
    obs = env.reset().observation
    np.testing.assert_allclose(obs["pose"], [1.5, 2.5, 0.0], atol=1e-3)
    ranges = obs["ranges"]
    assert np.all((ranges >= 0) & (ranges <= 1))
    # In the middle of a 1 m corridor, the side rays (60 cm at +-70 deg) reach the walls
    # and the central rays (75 cm, looking down the stem) do not.
    distance_to_wall = (0.5 - 0.1 * np.sin(np.radians(70))) / np.sin(np.radians(70))
    assert ranges[0] == pytest.approx(distance_to_wall / 0.6, abs=0.01)
    assert ranges[7] == pytest.approx(distance_to_wall / 0.6, abs=0.01)
    assert ranges[3] == 1.0 and ranges[4] == 1.0
    np.testing.assert_array_equal(obs["cues"], [0, 0])


def test_heading_is_unwrapped():
    env = robotmaze.load(tutor_walls=True, time_limit=float("inf"))
    tutor = BraitenbergTutor(env.task.robot, task.CONTROL_TIMESTEP_S)
    timestep = env.reset()
    tutor.reset(timestep.observation)
    headings = []
    for _ in range(420):  # One bottom (right, clockwise) loop.
        timestep = env.step(tutor(timestep.observation))
        headings.append(timestep.observation["pose"][2])
    assert min(headings) < -1.5 * np.pi  # Past -pi: not wrapped.
    assert np.all(np.abs(np.diff(headings)) < 0.5)


def test_tutor_ranges_see_tutor_walls_and_ranges_do_not():
    env = robotmaze.load(tutor_walls=True)
    env.reset()
    # Facing the right intersection's tutor wall, which closes the top branch first
    # (sequence RL: the first loop is the bottom one).
    env.physics.set_pose(2.5, 2.45, np.pi / 2)
    obs = env.task.get_observation(env.physics)
    assert env.task.tutor_walls()[TUTOR_WALLS.index("tutor_right_up")]
    assert obs["tutor_ranges"][3] < 0.6 < obs["ranges"][3]
    assert np.all(obs["tutor_ranges"] <= obs["ranges"])


def test_cues_light_in_the_stem_band_for_the_requested_loop():
    env = robotmaze.load(cues=True, sequence="LLR")
    env.reset()
    obs = env.task.get_observation(env.physics)
    np.testing.assert_array_equal(obs["cues"], [0, 1])  # [right, left]: L requested.
    env.physics.set_pose(0.5, 1.0, 0.0)
    np.testing.assert_array_equal(env.task.get_observation(env.physics)["cues"], [0, 0])


def test_same_seed_same_rollout():
    def positions(seed):
        env = robotmaze.load(seed=seed, tutor_walls=True)
        tutor = BraitenbergTutor(
            env.task.robot,
            task.CONTROL_TIMESTEP_S,
            heading_noise_rad=0.02,
            random=np.random.default_rng(seed),
        )
        timestep = env.reset()
        tutor.reset(timestep.observation)
        for _ in range(100):
            timestep = env.step(tutor(timestep.observation))
        return timestep.observation["pose"]

    np.testing.assert_array_equal(positions(3), positions(3))
    assert not np.array_equal(positions(3), positions(4))
