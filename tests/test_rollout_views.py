"""The rollout layouts: what makes each panel readable at 1600 x 1000, checked on the
blueprint objects, and the 3D camera's target checked against a real recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

import robotmaze
from robotmaze.recording import rollout_views


def _views(item) -> list:
    """Every view under a container or blueprint, depth first."""
    if isinstance(item, rrb.Blueprint):
        return _views(item.root_container)
    if isinstance(item, rrb.Container):
        return [view for child in item.contents for view in _views(child)]
    return [item]


def _by_name(container) -> dict:
    return {str(view.name): view for view in _views(container)}


def _component(view, archetype: str) -> list:
    """The values of every component of one of a view's property archetypes."""
    batches = view.properties[archetype].as_component_batches()
    return [batch.as_arrow_array().to_pylist() for batch in batches]


def test_the_sensor_plot_shows_its_legend_in_a_corner_on_a_fixed_scale():
    sensors = _by_name(rollout_views.rollout_view())["sensors (1 = nothing in range)"]
    assert _component(sensors, "ScalarAxis")[0] == [[0.0, 1.05]]
    assert _component(sensors, "PlotLegend")[0] == [3]  # Corner2D: LeftBottom


def test_the_events_table_shows_the_text_alone():
    """The step column is hidden (it was cut to "#1..."): the text starts with the step."""
    events = _by_name(rollout_views.rollout_view())["events"]
    columns = _component(events, "TextLogColumns")
    assert columns[0] == [{"timeline": "step", "visible": False}]
    assert [column["kind"] for column in columns[1]] == [3]  # "body" alone
    assert all(column["visible"] for column in columns[1])


def test_the_sequence_plots_keep_their_lines_below_the_legend():
    """The legends sit in the upper left corner, above the lines' range, so that they never
    cover where the lines start (they did, in the lower left corner)."""
    height = 5.0
    views = _by_name(rollout_views.sequence_view("cued/AABB", maze_size=(3.0, height)))
    decisions = views["requested vs taken (+1 L, -1 R)"]
    positions = views["x and y [m]"]
    # (view, the lines' top, the free part of the plot's height its legend needs: 4 lines
    # or 2, in a plot of 2/9 of the window's height)
    for view, top_of_lines, free in ((decisions, 1.0, 0.5), (positions, height, 0.3)):
        assert _component(view, "PlotLegend")[0] == [1]  # Corner2D: LeftTop
        low, high = _component(view, "ScalarAxis")[0][0]
        assert (high - top_of_lines) / (high - low) >= free, (low, high)


def test_titles_are_short_enough_for_a_third_of_the_window():
    views = {**_by_name(rollout_views.rollout_view(scene=True)),
             **_by_name(rollout_views.sequence_view("cued AABB", scene=True))}  # fmt: skip
    assert max(len(name) for name in views) <= 32, sorted(views, key=len)[-1]


def test_without_a_robot_the_3d_view_shows_the_whole_maze():
    view = rollout_views.scene_view()
    values = _component(view, "EyeControls3D")
    assert not any("tracking" in str(v) for v in values)


def test_the_3d_camera_follows_an_entity_the_recording_draws(tmp_path: Path):
    for robot in ("reference", "heavy"):
        env = robotmaze.load(robot, seed=0, tutor_walls=True, time_limit=float("inf"))
        log = robotmaze.run(env, robotmaze.BraitenbergTutor.for_env(env), 30, progress=False)
        path = tmp_path / f"{robot}.rrd"
        robotmaze.write_recording(path, env, log)
        logged = {str(p) for p in RrdReader(path).store().schema().entity_paths()}
        target = rollout_views.chassis_path("", robot)
        assert target in logged, (target, sorted(p for p in logged if "chassis" in p))
        view = rollout_views.scene_view(robot=robot)
        props = view.properties["EyeControls3D"]
        assert str(props.tracking_entity.as_arrow_array().to_pylist()[0]) == target


def test_the_robot_is_found_in_the_compiled_model():
    for robot in ("reference", "compact"):
        assert rollout_views.robot_in(robotmaze.load(robot).physics.model.ptr) == robot


def test_the_analysis_recording_follows_its_robot_in_the_rollout_tab():
    from robotmaze.recording import analysis_log

    cloud = (np.zeros(3), np.ones(3))
    blueprint = analysis_log.analysis_blueprint((3.0, 5.0), cloud, scene=True, robot="heavy")
    views = _by_name(blueprint)
    assert max(len(name) for name in views) <= 45, sorted(views, key=len)[-1]
    eye = views["3D maze"].properties["EyeControls3D"]
    target = eye.tracking_entity.as_arrow_array().to_pylist()[0]
    assert str(target) == rollout_views.chassis_path("run", "heavy")


def test_the_views_default_maze_size_is_the_shipped_arenas():
    env = robotmaze.load()
    assert tuple(env.task.layout.size) == rollout_views.MAZE_SIZE_M
