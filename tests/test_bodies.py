"""The default ESN on the body family: success judged in loops (a slow body gets the steps
its loops need), the measured traits (wheel lag, the failure's zone), the dataset length in
loop times, and scripts/bodies.py end to end on one body at tiny sizes."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import slow_log

from robotmaze.control import loop_time, rollout
from robotmaze.experiments import bodies
from robotmaze.experiments.closed_loop import (
    drive,
    drive_loops,
    follow,
    follows_in_loops,
    judged_in_loops,
)
from robotmaze.learning import dataset
from robotmaze.learning.training import train
from robotmaze.reservoir.config import load_config
from robotmaze.world import robot_family
from robotmaze.world.maze import arena_layout
from robotmaze.world.robot import ROBOTS_DIR

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "bodies.py"
# A tiny ESN for the end-to-end run (fast, not the tuned one).
TINY_ESN_TOML = """
preset = "uncued_blend"
units = 60
train_steps = 1200
warmup = 100
"""


def test_a_slow_body_is_judged_in_its_own_loops():
    """1200 steps a loop: the fixed verdict calls it a stall after 1000 steps and 7000
    steps hold 5 loops; in loops it has the steps for 18 and passes its 3 loops."""
    log = slow_log(1200, 3)
    pace = loop_time.loop_time([e.step for e in log.events if e.kind == "decision"])
    assert pace.budget() == 60 + 19 * 1200 > 7_000
    fixed = {"first_failure_step": 1010, "alternates": False}
    assert rollout.first_failure(log) == (1010, "stall")
    judged = judged_in_loops(fixed, log, 3, pace)
    assert judged["alternates"] is True and fixed["alternates"] is False
    assert judged["loop_verdict"] == {
        "loops_asked": 3,
        "loops_completed": 3,
        "alternated": True,
        "failure_step": None,
        "failure_kind": None,
        "end_step": 3 * 1200 + 10,
        "success": True,
    }
    assert judged_in_loops(fixed, log, 4, pace)["alternates"] is False
    row = bodies.verdict_row(loop_time.judge(log, 4, pace), log)
    assert row["failure_kind"] == bodies.TOO_FEW_LOOPS and row["failure_zone"] is not None


def test_follows_in_loops_asks_the_first_loops_only():
    log = slow_log(1200, 3)
    pace = loop_time.loop_time([e.step for e in log.events if e.kind == "decision"])
    summary = {"decisions_taken": "LRL", "requested": "LRR", "alternates": False}
    two = judged_in_loops(summary, log, 2, pace)
    assert follows_in_loops(two, log, 2)  # The third decision, wrong, is beyond them.
    assert not follows_in_loops(judged_in_loops(summary, log, 3, pace), log, 3)
    log.collisions[2 * 1200 + 11] = True  # After the second loop ended: not counted.
    assert follows_in_loops(two, log, 2)
    log.collisions[700] = True
    assert not follows_in_loops(two, log, 2)


@pytest.fixture(scope="module")
def tiny_esn(tmp_path_factory):
    """A 60-unit ESN fitted on 1,200 steps of the reference robot's tutor data."""
    path = tmp_path_factory.mktemp("tiny") / "tiny.toml"
    path.write_text(TINY_ESN_TOML)
    data, _ = dataset.generate(steps=1_600, seed=0, progress=False)
    model, result = train(data, load_config(path), 0)
    return model, result["extra"]["closed_loop_start"], loop_time.loop_time(data.decision_steps)


def test_the_loop_mode_drives_the_budget_and_the_default_is_unchanged(tiny_esn):
    """`drive_loops` is `drive` for the body's budget, step for step, plus the verdict in
    loops; `follow` without a pace gives what it gave, with one it judges in loops."""
    model, start, pace = tiny_esn
    checkpoint = model.checkpoint()
    plain, plain_log = drive(model, start, pace.budget(1), seed=0)
    model.restore(checkpoint)
    looped, looped_log = drive_loops(model, start, pace, 1, seed=0)
    model.restore(checkpoint)
    assert looped_log.steps == pace.budget(1) == plain_log.steps
    np.testing.assert_array_equal(looped_log.pose, plain_log.pose)
    verdict = looped.pop("loop_verdict")
    assert looped.pop("alternates") == verdict["success"]
    assert looped == {k: v for k, v in plain.items() if k != "alternates"}
    capped, _ = drive_loops(model, start, pace, 1, max_steps=50, seed=0)
    model.restore(checkpoint)
    assert capped["steps"] == 50 and capped["alternates"] is False

    by_steps, _ = follow(model, start, ["RL"], 0, pace.budget(1))
    assert "loop_verdict" not in by_steps["RL"]
    assert by_steps["RL"] == {**plain, "follows": by_steps["RL"]["follows"]}
    by_loops, _ = follow(model, start, ["RL"], 0, pace.budget(1), pace=pace, loops=1)
    assert by_loops["RL"]["loop_verdict"] == verdict
    assert by_loops["RL"]["follows"] == follows_in_loops(by_loops["RL"], plain_log, 1)


def test_the_dataset_holds_the_fit_then_test_loops_of_the_body():
    reference, slow = loop_time.LoopTime(395.0, 60, 10), loop_time.LoopTime(1168.0, 80, 10)
    assert bodies.data_steps(reference, 45_000, 13) == 45_000 + 5_135
    assert bodies.data_steps(slow, 45_000, 13) == 45_000 + 13 * 1168
    assert bodies.data_steps(slow, 45_000, 10**6) == dataset.MAX_STEPS


def test_weak_wheels_lag_more():
    """The wheel lag from a MuJoCo step response: the same body with a quarter of its
    actuator gain and a weak force range lags longer; the reference robot's is short."""
    body = robot_family.draw_body(0)
    weak = dataclasses.replace(body, kv=body.kv / 4, force_range_n_m=0.3)
    lag, weak_lag = (bodies.wheel_lag_s(robot_family.body_xml(b)) for b in (body, weak))
    reference = bodies.wheel_lag_s((ROBOTS_DIR / "reference.xml").read_text())
    assert 0 < lag < weak_lag and weak_lag > 1.5 * lag
    assert 0 < reference < 0.5


def test_a_failure_is_placed_in_a_zone_of_the_maze():
    layout = arena_layout()
    for zone in ("left_intersection", "right_intersection"):
        xmin, ymin, xmax, ymax = layout.zones[zone]
        assert bodies.zone_of((xmin + xmax) / 2, (ymin + ymax) / 2) == zone
    xmin, ymin, xmax, ymax = layout.bounds
    assert bodies.zone_of(xmax + 1.0, ymax + 1.0) == bodies.OUTSIDE
    assert bodies.speed_m_per_step(np.array([[0, 0, 0], [0.02, 0, 0], [0.02, 0.01, 0]])) == (
        pytest.approx(0.015)
    )


def test_point_biserial_correlations_say_which_trait_goes_with_failure():
    def row(success: bool, lag: float) -> dict:
        traits = {"chassis_shape": "box", "caster_layout": "front", "kv": 1.0, "seed": 3}
        return {"esn": {"success": success}, "traits": traits, "measured": {"wheel_lag_s": lag}}

    rows = [row(True, 0.02), row(True, 0.03), row(False, 0.2), row(False, 0.25), row(True, 0.01)]
    table = bodies.trait_correlations(rows)
    assert table["wheel_lag_s"]["r"] > 0.9 and table["wheel_lag_s"]["p"] < 0.05
    assert table["wheel_lag_s"]["mean_failed"] == pytest.approx(0.225)
    assert table["kv"]["r"] is None  # The same in every run.
    assert "seed" not in table


def test_bad_options_are_one_line_and_exit_2(tmp_path):
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--bodies", "0", "--out", str(tmp_path / "b.json")],
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "bodies: error: bodies must be a whole number in [1, 100000], got 0"
    ]
    assert not list(tmp_path.iterdir())


def test_the_script_measures_two_bodies_end_to_end(tmp_path):
    """Bodies 0 and 1, one data seed, a 60-unit ESN fitted on 1,200 steps, one loop asked.
    With the dataset's heading noise the tutor gets body 0 stuck (no decision in its
    probe): that run is reported apart, without an ESN. Body 1 runs in full. The outputs
    are written, the rates count the runs, the verdicts are the verdicts."""
    config = tmp_path / "tiny.toml"
    config.write_text(TINY_ESN_TOML)
    out = tmp_path / "bodies.json"
    command = [sys.executable, str(SCRIPT), "--bodies", "2", "--data-seeds", "1"]
    command += ["--seed", "3", "--loops", "1", "--test-loops", "1", "--config", str(config)]
    command += ["--out", str(out), "--no-progress"]
    result = subprocess.run(
        command, capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"}
    )
    assert result.returncode == 0, result.stderr
    results = json.loads(out.read_text())
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = out.with_suffix(".md").read_text()
    assert "# The default ESN on 2 generated bodies" in report and "| 1 | 3 | yes |" in report
    stuck, run = results["runs"]
    assert (stuck["body"], run["body"], run["data_seed"], results["data_seeds"]) == (0, 1, 3, [3])
    assert stuck["esn"] is None and stuck["probe_steps"] == bodies.MAX_PROBE_STEPS
    assert stuck["tutor"]["success"] is False and stuck["tutor"]["failure_kind"] == "stall"
    assert stuck["tutor"]["failure_zone"] in (*bodies.ZONE_ORDER, bodies.OUTSIDE)
    assert results["tutor_failed"]["bodies"] == [0] and results["tutor_failed"]["esn"]["runs"] == 0
    assert results["tutor_failures_by_kind"] == {"stall": 1}
    pace = run["measured"]["loop_steps"]
    assert 300 < pace < 500  # Body 1 drives about as fast as the reference robot.
    assert run["data_steps"] == 1200 + int(np.ceil(run["probe_pace"]["loop_steps"]))
    assert run["tutor"]["success"] and results["tutor"]["successes"] == 1
    esn = run["esn"]
    assert esn["steps"] == int(np.ceil(run["measured"]["first_decision_step"] + 2 * pace))
    assert results["esn"]["runs"] == 1
    assert results["esn"]["successes"] == int(esn["success"])
    assert esn["success"] == (
        esn["loops_completed"] >= 1 and esn["alternated"] and esn["failure_step"] is None
    )
    if not esn["success"]:
        assert esn["failure_zone"] in (*bodies.ZONE_ORDER, bodies.OUTSIDE)
        assert results["failures_by_kind"] == {esn["failure_kind"]: 1}
    for r in (stuck, run):
        assert 0 < r["measured"]["wheel_lag_s"] < 1
    assert 0.005 < run["measured"]["speed_m_per_step"] < 0.03
    assert -10 < esn["open_loop"]["r2"] <= 1
    assert run["traits"]["seed"] == 1 and "provenance" in results
