"""The body family: generated robot files follow the contract, are reproducible, cover the
shipped robots; bad ranges are refused in one line; success is judged in loops."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import slow_log

from robotmaze.cli import main
from robotmaze.control import loop_time, rollout
from robotmaze.control.tutor import BraitenbergTutor
from robotmaze.errors import UsageError
from robotmaze.world import robot_family
from robotmaze.world.robot import ROBOTS_DIR, check_robot, shipped_robots
from robotmaze.world.task import load

# The traits of a contract robot written outside the project, as a user reported them: a
# 15 x 15 cm box chassis at 5 cm, sensors on a ring of 9.5 cm at 7 cm height, 5 cm wheels
# on a 20 cm track, 1.5 kg, dragging casters front and back, kv 0.25, force range +-0.8,
# ctrlrange +-25 rad/s.
EXAMPLE = robot_family.Body(
    seed=0,
    chassis_shape="box",
    chassis_half_size_m=0.075,
    chassis_half_height_m=0.025,
    chassis_clearance_m=0.025,
    wheel_radius_m=0.05,
    track_width_m=0.2,
    axle_x_m=0.0,
    total_mass_kg=1.5,
    wheel_mass_kg=0.05,
    tyre_friction=1.0,
    caster_layout="front_back",
    caster_radius_m=0.01,
    caster_position=0.8,
    dragging_casters=True,
    sensor_ring_radius_m=0.095,
    sensor_height_m=0.07,
    sensor_angles_deg=robot_family.PAPER_SENSOR_ANGLES_DEG,
    side_cutoff_m=0.6,
    central_cutoff_m=0.75,
    kv=0.25,
    force_range_n_m=0.8,
    ctrlrange_rad_s=25.0,
)


def test_hundred_generated_robots_follow_the_contract(tmp_path):
    """Compiled and checked as `check-robot` does; traits inside the ranges they came from,
    the speed requirement met, and rays that clear the wheels."""
    for seed in range(100):
        text = robot_family.make_robot(seed)
        path = tmp_path / f"r{seed}.xml"
        path.write_text(text)
        traits = robot_family.read_traits(path)  # Runs `check_robot` on the file.
        assert robot_family.outside(traits) == [], seed
        assert traits["ctrlrange_margin"] >= 1.0, seed
        assert not robot_family.rays_see_own_wheels(text), seed
        body = robot_family.draw_body(seed)  # What was drawn, read back from the file.
        assert (traits["chassis_shape"], traits["caster_layout"], traits["dragging_casters"]) == (
            body.chassis_shape,
            body.caster_layout,
            body.dragging_casters,
        ), seed
        assert traits["wheel_radius_m"] == pytest.approx(body.wheel_radius_m), seed
        assert traits["total_mass_kg"] == pytest.approx(body.total_mass_kg), seed


def test_the_same_seed_gives_the_same_file():
    assert robot_family.make_robot(7) == robot_family.make_robot(7)
    assert robot_family.make_robot(7) != robot_family.make_robot(8)
    narrow = robot_family.Ranges(wheel_radius_m=(0.03, 0.03))
    assert robot_family.make_robot(7, narrow) != robot_family.make_robot(7)
    assert robot_family.draw_body(7, narrow).wheel_radius_m == 0.03


def test_the_family_varies_its_discrete_traits():
    bodies = [robot_family.draw_body(seed) for seed in range(40)]
    assert {b.chassis_shape for b in bodies} == set(robot_family.CHASSIS_SHAPES)
    assert {b.caster_layout for b in bodies} == set(robot_family.CASTER_LAYOUTS)
    assert {b.dragging_casters for b in bodies} == {True, False}
    lone = [b for b in bodies if b.caster_layout != "front_back" and b.axle_x_m]
    # A lone caster sits opposite the axle's offset, so that the body stands on a tripod.
    assert all((b.axle_x_m < 0) == (b.caster_layout == "front") for b in lone)


@pytest.mark.parametrize("name", ["reference", "compact", "heavy"])
def test_the_default_ranges_cover_the_shipped_robots(name):
    traits = robot_family.read_traits(shipped_robots()[name])
    assert robot_family.outside(traits) == []


def test_the_default_ranges_cover_the_reported_robot(tmp_path):
    path = tmp_path / "example.xml"
    path.write_text(robot_family.body_xml(EXAMPLE))
    traits = robot_family.read_traits(path)
    assert robot_family.outside(traits) == []
    assert traits["chassis_shape"] == "box" and traits["dragging_casters"]
    assert traits["ctrlrange_margin"] == pytest.approx(25 / 20)  # (0.4 + 6 x 0.1) / 0.05.
    assert traits["sensor_ring_radius_m"] == pytest.approx(0.095, abs=1e-5)


def test_outside_names_a_trait_out_of_range():
    traits = robot_family.read_traits(shipped_robots()["heavy"])
    narrow = robot_family.Ranges(total_mass_kg=(0.5, 2.0), box_probability=1.0)
    problems = robot_family.outside(traits, narrow)
    assert any(p.startswith("total_mass_kg 3") for p in problems)
    assert any(p.startswith("chassis_shape cylinder") for p in problems)


def test_the_example_ranges_file_holds_the_defaults():
    assert robot_family.ranges_from_toml(ROBOTS_DIR / "family_ranges.toml") == (
        robot_family.Ranges()
    )


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("wheel_radios_m = [0.02, 0.04]", "'wheel_radios_m'"),
        ("track_width_m = [0.2, 0.1]", "'track_width_m': min 0.2 is above max 0.1"),
        ("wheel_radius_m = [-0.02, 0.04]", "'wheel_radius_m' must lie in"),
        ("kv = 0.5", "'kv' must be [min, max]"),
        ("box_probability = 1.5", "'box_probability'"),
        ("[caster_layouts]\nsideways = 1.0", "'caster_layouts.sideways' is unknown"),
        ("kv = [0.2", "unreadable ranges file"),
    ],
)
def test_bad_ranges_are_one_line_naming_the_key(tmp_path, text, names):
    path = tmp_path / "ranges.toml"
    path.write_text(text + "\n")
    with pytest.raises(UsageError) as error:
        robot_family.ranges_from_toml(path)
    message = str(error.value)
    assert names in message and "\n" not in message and str(path) in message


def test_ranges_without_clear_rays_are_refused():
    """Low sensors on a ring inside big wheels: every draw's outer rays start in a wheel."""
    blind = robot_family.Ranges(
        sensor_height_m=(0.03, 0.03),
        sensor_ring_radius_m=(0.08, 0.08),
        wheel_radius_m=(0.05, 0.05),
        track_width_m=(0.16, 0.16),
        axle_offset_m=(0.0, 0.0),
    )
    with pytest.raises(UsageError, match="see its own wheels"):
        robot_family.draw_body(0, blind)


def test_make_robot_writes_the_file_atomically(tmp_path, capsys):
    out = tmp_path / "robots" / "r.xml"
    assert main(["make-robot", "--seed", "5", "--out", str(out)]) == 0
    assert out.read_text() == robot_family.make_robot(5)
    assert check_robot(out).name == "family_5"
    assert "check-robot" in capsys.readouterr().out
    ranges = tmp_path / "ranges.toml"
    ranges.write_text("kv = [0.3, 0.3]\n")
    assert main(["make-robot", "--seed", "5", "--ranges", str(ranges), "--out", str(out)]) == 0
    assert 'kv="0.3"' in out.read_text()
    assert sorted(p.name for p in out.parent.iterdir()) == ["r.xml"]  # No temporary left.


def _exit_status(argv: list[str]) -> int:
    """`main`'s exit status, also where argparse exits (SystemExit) on a bad argument."""
    try:
        return main(argv)
    except SystemExit as exit_:
        return int(exit_.code)


@pytest.mark.parametrize("case", ["negative seed", "bad ranges", "missing ranges", "not xml"])
def test_make_robot_exits_2_on_bad_input(tmp_path, capsys, case):
    out = tmp_path / "r.xml"
    out.write_text("old")
    bad = tmp_path / "bad.toml"
    bad.write_text("wheel_radius_m = [0.05, 0.02]\n")
    argv = {
        "negative seed": ["--seed", "-1", "--out", str(out)],
        "bad ranges": ["--seed", "1", "--ranges", str(bad), "--out", str(out)],
        "missing ranges": ["--seed", "1", "--ranges", str(tmp_path / "no.toml"), "--out", str(out)],
        "not xml": ["--seed", "1", "--out", str(tmp_path / "r.txt")],
    }[case]
    assert _exit_status(["make-robot", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "robotmaze make-robot: error:" in err
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "r.xml"]


# Success judged in loops.


def _tutor_decisions(perturb: str | None, steps: int) -> tuple[list[int], object]:
    env = load("reference", seed=0, time_limit=float("inf"), tutor_walls=True, perturb=perturb)
    log = rollout.run(env, BraitenbergTutor.for_env(env), steps, progress=False)
    return [e.step for e in log.events if e.kind == "decision"], log


def test_a_slow_body_gets_a_larger_budget():
    """Wheels at 60% of the commanded speed: longer loops, so more steps for 18 loops."""
    reference, log = _tutor_decisions(None, 1400)
    slow, _ = _tutor_decisions("wheel_gain=0.6", 2200)
    pace, slow_pace = loop_time.loop_time(reference), loop_time.loop_time(slow)
    assert 350 < pace.loop_steps < 450  # About 395 steps a loop on the reference robot.
    assert slow_pace.loop_steps > 1.4 * pace.loop_steps
    assert slow_pace.budget() > pace.budget()
    assert pace.budget(18) == pytest.approx(pace.first_decision_step + 19 * pace.loop_steps, abs=1)
    verdict = loop_time.judge(log, loops=2)
    assert verdict.success and verdict.loops_completed >= 2 and verdict.end_step < log.steps
    too_many = loop_time.judge(log, loops=10)
    assert not too_many.success and too_many.end_step is None


def test_a_loop_time_needs_two_decisions():
    with pytest.raises(UsageError, match="at least 2 decisions"):
        loop_time.loop_time([120])
    with pytest.raises(UsageError, match="increase"):
        loop_time.loop_time([400, 100])
    assert dataclasses.asdict(loop_time.loop_time([100, 500, 880, 1300])) == {
        "loop_steps": 400.0,
        "first_decision_step": 100,
        "loops": 3,
    }


def test_a_slow_body_does_not_stall_within_its_own_loop_time():
    """1200 steps a loop: a stall in steps (1000), not one in loops (2.5 loop times)."""
    log = slow_log(1200, 3)
    pace = loop_time.loop_time([e.step for e in log.events if e.kind == "decision"])
    assert loop_time.stall_steps(pace) == 3000
    assert loop_time.stall_steps(loop_time.LoopTime(395.0, 60, 5)) == rollout.STALL_STEPS
    assert rollout.first_failure(log) == (1010, "stall")
    verdict = loop_time.judge(log, loops=3, pace=pace)
    assert verdict.success and verdict.end_step == 3 * 1200 + 10
    log.collisions[700] = True
    assert loop_time.judge(log, loops=3, pace=pace).failure == (700, "collision")


def test_a_body_that_rears_up_is_drawn_again():
    """Seed 24's first draw with clear rays: one front caster, 0.73 kg on strong wheels;
    it rears up onto its chassis' edge as it starts and rides there."""
    random = np.random.default_rng(24)
    first = robot_family._draw(24, random, robot_family.Ranges())
    assert not robot_family.rays_see_own_wheels(robot_family.body_xml(first))
    assert first.caster_layout == "front"
    assert robot_family.driving_tilt_deg(robot_family.body_xml(first)) > 40
    kept = robot_family.draw_body(24)
    assert kept != first
    tilt = robot_family.driving_tilt_deg(robot_family.make_robot(24))
    assert tilt <= robot_family.MAX_DRIVING_TILT_DEG
    assert robot_family.driving_tilt_deg(robot_family.make_robot(1)) < 1  # Level, one caster.


def test_a_family_name_is_a_robot_every_command_takes(tmp_path, monkeypatch):
    """`family:SEED` resolves to the generated file of that seed (written once into the
    cache folder, under a digest of its text) and passes the contract; a bad seed is one
    line."""
    from robotmaze.world.robot import RobotContractError, resolve

    monkeypatch.setenv(robot_family.CACHE_VARIABLE, str(tmp_path))
    robot_family.family_path.cache_clear()
    path = resolve("family:3")
    assert path.parent.parent == tmp_path and path.name.startswith("family_3_")
    assert path.read_text() == robot_family.make_robot(3)
    assert check_robot("family:3").name == "family_3"
    written = path.stat().st_mtime_ns
    robot_family.family_path.cache_clear()
    assert resolve("family:3") == path and path.stat().st_mtime_ns == written  # Not rewritten.
    for bad in ("family:", "family:x", "family:-1"):
        with pytest.raises(RobotContractError, match="give the body's seed"):
            resolve(bad)
    robot_family.family_path.cache_clear()
