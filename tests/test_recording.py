"""Tests for the rollout recording: write a synthetic rollout, then read the .rrd back."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest
import rerun as rr
import rerun.chunk as rrc

import robotmaze
from robotmaze.control import posed_rollout
from robotmaze.control.tutor import BraitenbergTutor
from robotmaze.recording.rollout_log import log_rollout, write_rollout
from robotmaze.recording.switches import cue_switches, switches
from robotmaze.world.maze import TUTOR_WALLS, MazeLayout
from robotmaze.world.trajectory import NUM_SENSORS, Event, Trajectory

RERUN_CLI = pathlib.Path(sys.executable).with_name("rerun")
WALL_THICKNESS_M = 0.05
STEPS = 300
SERIES_NAME = "esn/output"


def _box(xmin: float, ymin: float, xmax: float, ymax: float) -> list[list[float]]:
    """Counter-clockwise corners of an axis-aligned rectangle."""
    return [[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]]


@pytest.fixture
def layout() -> MazeLayout:
    """The reference 3 m x 5 m figure-eight maze."""
    t = WALL_THICKNESS_M
    walls = [
        _box(-t, -t, 3 + t, 0),  # bottom
        _box(-t, 5, 3 + t, 5 + t),  # top
        _box(-t, 0, 0, 5),  # left
        _box(3, 0, 3 + t, 5),  # right
        _box(1, 1, 2, 2),  # lower block
        _box(1, 3, 2, 4),  # upper block
    ]
    tutor = {
        "tutor_left_up": [(0, 2.5), (1, 3)],
        "tutor_left_down": [(0, 2.5), (1, 2)],
        "tutor_right_down": [(2, 2), (3, 2.5)],
        "tutor_right_up": [(2, 3), (3, 2.5)],
    }
    return MazeLayout(
        walls=np.array(walls, dtype=float),
        tutor_walls=np.array([tutor[name] for name in TUTOR_WALLS], dtype=float),
        zones={
            "stem": (1.0, 2.0, 2.0, 3.0),
            "top_loop": (0.0, 3.0, 3.0, 5.0),
            "bottom_loop": (0.0, 0.0, 3.0, 2.0),
            "left_intersection": (0.0, 2.0, 1.0, 3.0),
            "right_intersection": (2.0, 2.0, 3.0, 3.0),
        },
        size=(3.0, 5.0),
    )


def _trajectory(steps: int) -> Trajectory:
    """A robot circling the maze centre once every 300 steps, with rays, walls and events."""
    traj = Trajectory.empty(steps)
    angle = np.linspace(0.0, 2 * np.pi * steps / 300, steps, endpoint=False)
    traj.pose[:, 0] = 1.5 + 1.2 * np.cos(angle)
    traj.pose[:, 1] = 2.5 + 2.0 * np.sin(angle)
    traj.pose[:, 2] = angle + np.pi / 2
    sensor_angles = np.deg2rad(np.linspace(-70, 70, NUM_SENSORS))
    ray_dirs = traj.pose[:, 2:3] + sensor_angles  # (T, 8)
    traj.ranges[:] = 0.5 + 0.5 * np.sin(angle[:, None] + sensor_angles)
    traj.ray_origins[:] = traj.pose[:, None, :2]
    traj.ray_ends[:] = traj.ray_origins + 0.5 * traj.ranges[..., None] * np.stack(
        [np.cos(ray_dirs), np.sin(ray_dirs)], axis=-1
    )
    traj.wheel_commands[:] = [4.0, 5.0]
    traj.heading_command[:] = traj.pose[:, 2] + 0.1
    traj.collisions[10:15] = True
    traj.tutor_walls[50:100, 0] = True
    traj.tutor_walls[200:, 2] = True
    traj.cues[20:40, 1] = 1.0
    traj.events = [
        Event(30, "stem_pass"),
        Event(60, "decision", "L"),
        Event(180, "stem_pass"),
        Event(210, "decision", "R"),
    ]
    traj.series[SERIES_NAME] = np.sin(angle)
    return traj


def _temporal_steps(reader: rrc.RrdReader, entity: str) -> np.ndarray:
    """The `step` values of every temporal row logged at exactly `entity`."""
    chunks = reader.stream().filter(content=entity, is_static=False).to_chunks()
    return np.concatenate([c.to_record_batch().column("step").to_numpy() for c in chunks])


def test_write_rollout_contents(tmp_path: pathlib.Path, layout: MazeLayout) -> None:
    """The file holds the promised entities, one robot row per step, and a blueprint."""
    path = tmp_path / "rollout.rrd"
    write_rollout(path, layout, _trajectory(STEPS), description="# Test rollout")

    assert path.is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["rollout.rrd"]  # no temp file left

    reader = rrc.RrdReader(path)
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1  # the default blueprint is embedded
    entities = set(reader.store().schema().entity_paths())
    expected = {
        "/maze/walls",
        "/maze/zones/stem",
        "/maze/trail",
        "/maze/robot",
        "/maze/robot/heading",
        "/maze/robot/rays",
        "/maze/tutor_walls/tutor_left_up",
        "/maze/decisions",
        "/sensors",
        "/commands/wheels",
        "/commands/heading",
        "/pose/heading",
        "/cues",
        "/events/stem_passes",
        "/events/decisions",
        "/description",
        f"/series/{SERIES_NAME}",
    }
    assert expected <= entities, expected - entities

    robot_steps = _temporal_steps(reader, "/maze/robot")
    assert len(robot_steps) == STEPS
    assert robot_steps.min() == 0 and robot_steps.max() == STEPS - 1
    # Tutor wall 0 is switched on at step 50 and off at step 100; nothing else is logged.
    np.testing.assert_array_equal(
        _temporal_steps(reader, "/maze/tutor_walls/tutor_left_up"), [50, 100]
    )
    np.testing.assert_array_equal(_temporal_steps(reader, "/events/decisions"), [60, 210])


def test_rrd_verify(tmp_path: pathlib.Path, layout: MazeLayout) -> None:
    """The rerun CLI accepts the file (footer included)."""
    path = tmp_path / "rollout.rrd"
    write_rollout(path, layout, _trajectory(STEPS))
    home = tmp_path / "home"
    env = {
        **os.environ,
        "HOME": str(home),
        "XDG_CONFIG_HOME": str(home / "config"),
        "XDG_DATA_HOME": str(home / "data"),
        "XDG_CACHE_HOME": str(home / "cache"),
    }
    subprocess.run([RERUN_CLI, "analytics", "disable"], env=env, check=True, capture_output=True)
    result = subprocess.run(
        [RERUN_CLI, "rrd", "verify", path], check=False, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr


def test_prefix(tmp_path: pathlib.Path, layout: MazeLayout) -> None:
    """With a prefix, every entity lives under it."""
    path = tmp_path / "rollout.rrd"
    write_rollout(path, layout, _trajectory(STEPS), prefix="runs/best")

    entities = set(rrc.RrdReader(path).store().schema().entity_paths())
    assert {
        "/runs/best/maze/robot",
        "/runs/best/sensors",
        "/runs/best/events/decisions",
        f"/runs/best/series/{SERIES_NAME}",
    } <= entities
    assert not [e for e in entities if e.startswith(("/maze", "/sensors", "/series"))]


def test_two_rollouts_in_one_recording(tmp_path: pathlib.Path, layout: MazeLayout) -> None:
    """`log_rollout` puts several rollouts side by side in one stream, under prefixes."""
    path = tmp_path / "runs.rrd"
    rec = rr.RecordingStream("robotmaze_test", recording_id="two-runs")
    rec.save(path)
    log_rollout(rec, layout, _trajectory(STEPS), prefix="runs/a")
    log_rollout(rec, layout, _trajectory(STEPS).truncated(STEPS // 2), prefix="runs/b")
    rec.flush()
    rec.disconnect()

    reader = rrc.RrdReader(path)
    assert len(_temporal_steps(reader, "/runs/a/maze/robot")) == STEPS
    assert len(_temporal_steps(reader, "/runs/b/maze/robot")) == STEPS // 2


def test_failed_write_keeps_old_file(tmp_path: pathlib.Path, layout: MazeLayout) -> None:
    """A write that fails half-way leaves the previous file and no temp file."""
    path = tmp_path / "rollout.rrd"
    path.write_bytes(b"previous")
    broken = _trajectory(STEPS)
    broken.ranges = broken.ranges[:-1]  # one row short: send_columns must refuse it

    with pytest.raises(ValueError):
        write_rollout(path, layout, broken)

    assert path.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["rollout.rrd"]


def test_write_speed(tmp_path: pathlib.Path, layout: MazeLayout) -> None:
    """50k steps are written in seconds, i.e. in columns, not per step."""
    steps = 50_000
    traj = _trajectory(steps)
    start = time.perf_counter()
    write_rollout(tmp_path / "long.rrd", layout, traj)
    elapsed_s = time.perf_counter() - start
    print(f"wrote {steps} steps in {elapsed_s:.2f} s")
    assert elapsed_s < 30.0  # per-step logging would take minutes
    assert len(_temporal_steps(rrc.RrdReader(tmp_path / "long.rrd"), "/maze/robot")) == steps


def test_scene_leaves_the_2d_entities_alone(tmp_path: pathlib.Path) -> None:
    """With the 3D scene (a real rollout, poses recorded), the file holds the same 2D
    entities as without it, with the same rows, and the scene only under `scene/`."""
    env = robotmaze.load(seed=0, tutor_walls=True, time_limit=float("inf"))
    log = posed_rollout.run(env, BraitenbergTutor.for_env(env, seed=0), 100, progress=False)
    write_rollout(tmp_path / "flat.rrd", env.task.layout, log)
    write_rollout(tmp_path / "3d.rrd", env.task.layout, log, model=env.physics.model.ptr)
    flat, full = (rrc.RrdReader(tmp_path / f"{n}.rrd") for n in ("flat", "3d"))
    flat_entities = set(flat.store().schema().entity_paths())
    full_entities = set(full.store().schema().entity_paths())
    assert {e for e in full_entities if not e.startswith("/scene")} == flat_entities
    assert "/scene/rays" in full_entities
    for entity in ("/maze/robot", "/maze/robot/rays", "/sensors"):
        np.testing.assert_array_equal(_temporal_steps(flat, entity), _temporal_steps(full, entity))


def test_a_switched_series_is_one_row_per_switch():
    """One row where the series changes, holding one instance while on and none while off."""
    steps, lengths = switches(np.array([False, True, True, False, True]))
    assert steps.tolist() == [1, 3, 4] and lengths.tolist() == [1, 0, 1]
    steps, lengths = switches(np.array([True, True, False]))  # On from the start.
    assert steps.tolist() == [0, 2] and lengths.tolist() == [1, 0]
    assert switches(np.zeros(4, bool))[0].size == 0
    cues = np.array([[0, 0], [1, 0], [1, 0], [0, 1], [0, 0], [1, 1]], float)
    steps, lengths, loops = cue_switches(cues)  # [right, left]; both on: the right one.
    assert steps.tolist() == [1, 3, 4, 5] and lengths.tolist() == [1, 1, 0, 1]
    assert loops == ["R", "L", "R"]


def test_every_event_line_starts_with_its_step(tmp_path: pathlib.Path, layout: MazeLayout) -> None:
    """The events table shows the text alone (a step column is cut in a narrow panel), so
    each entry's text says the step it happened at."""
    path = tmp_path / "rollout.rrd"
    write_rollout(path, layout, _trajectory(STEPS))
    reader = rrc.RrdReader(path)
    texts = {}
    for entity in ("/events/stem_passes", "/events/decisions", "/events/collisions"):
        chunks = reader.stream().filter(content=entity, is_static=False).to_chunks()
        batches = [c.to_record_batch() for c in chunks]
        column = next(n for n in batches[0].schema.names if n.endswith("TextLog:text"))
        steps = np.concatenate([b.column("step").to_numpy() for b in batches])
        lines = [t for b in batches for t in b.column(column).to_pylist()]
        texts[entity] = [(int(s), t[0]) for s, t in zip(steps, lines, strict=True)]
    assert texts["/events/decisions"] == [(60, "60: decision L"), (210, "210: decision R")]
    assert texts["/events/stem_passes"] == [(30, "30: stem pass"), (180, "180: stem pass")]
    assert texts["/events/collisions"] == [(10, "10: collision")]
