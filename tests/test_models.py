"""Every robot in the arena compiles and steps with random actions, warning- and NaN-free.

The Menagerie model test, applied to the composed scene the task builds.
"""

import mujoco
import numpy as np
import pytest

from robotmaze.world import robot, task

ROBOTS = sorted(robot.shipped_robots())
SIMULATED_S = 2.0


def test_at_least_three_robots_ship():
    assert "reference" in ROBOTS
    assert len(ROBOTS) >= 3


@pytest.mark.parametrize("name", ROBOTS)
def test_robot_in_arena_steps_cleanly(name):
    params = robot.check_robot(name)
    arena, _ = task.compose(params)
    physics = task.Physics.from_mjcf_model(arena)
    model, data = physics.model.ptr, physics.data.ptr
    assert model.opt.timestep == task.PHYSICS_TIMESTEP_S
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    for _ in range(int(SIMULATED_S / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert data.warning.number.sum() == 0, [
        mujoco.mjtWarning(i).name for i in np.flatnonzero(data.warning.number)
    ]
    # Random wheel commands must not flip or launch the robot.
    assert abs(data.qpos[2]) < 0.05


@pytest.mark.parametrize("name", ROBOTS)
def test_robot_parameters_come_from_the_model(name):
    params = robot.check_robot(name)
    model = mujoco.MjModel.from_xml_path(str(params.path))
    wheel = model.body("left_wheel")
    assert params.track_width == pytest.approx(2 * abs(wheel.pos[1]))
    assert params.wheel_radius == pytest.approx(model.geom("left_wheel").size[0])
    assert params.sensor_cutoffs[3] == pytest.approx(1.25 * params.sensor_cutoffs[0])
    assert np.all(np.diff(params.sensor_angles) > 0)


def test_reference_robot_matches_the_paper_layout():
    params = robot.check_robot("reference")
    np.testing.assert_allclose(
        np.degrees(params.sensor_angles), [-70, -50, -30, -10, 10, 30, 50, 70], atol=1e-3
    )
    np.testing.assert_allclose(params.sensor_cutoffs, [0.6] * 3 + [0.75] * 2 + [0.6] * 3)


def test_arena_layout_is_the_reference_geometry():
    env_physics = task.Physics.from_mjcf_model(task.compose(robot.check_robot(None))[0])
    from robotmaze.world.maze import MazeLayout

    layout = MazeLayout.from_model(env_physics.model.ptr)
    assert layout.size == (3.0, 5.0)
    assert layout.zones["stem"] == (1.0, 2.0, 2.0, 3.0)
    np.testing.assert_allclose(layout.tutor_walls[0], [[0, 2.5], [1, 3]], atol=1e-6)
    np.testing.assert_allclose(layout.tutor_walls[2], [[2, 2], [3, 2.5]], atol=1e-6)
    # Inner faces of the walls lie on the corridor lines.
    xs, ys = layout.walls[..., 0], layout.walls[..., 1]
    for line in (0.0, 1.0, 2.0, 3.0):
        assert np.isclose(xs, line).any()
    for line in (0.0, 1.0, 2.0, 3.0, 4.0, 5.0):
        assert np.isclose(ys, line).any()
    # Tutor walls collide with nothing and are invisible to rangefinders (alpha 0).
    model = env_physics.model.ptr
    for name in ("tutor_left_up", "tutor_left_down", "tutor_right_down", "tutor_right_up"):
        geom = model.geom(name)
        assert geom.contype[0] == 0 and geom.conaffinity[0] == 0
        assert geom.rgba[3] == 0
