"""Robustness tooling at a tiny size: check-robot on every shipped robot, the sweep script."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SMALL_CUED_ESN_TOML, SMALL_ESN_TOML
from rerun.chunk import RrdReader

from robotmaze.world import robot

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", sorted(robot.shipped_robots()))
def test_check_robot_on_every_shipped_robot(name):
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "check-robot", name, "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    params = robot.check_robot(name)
    assert found["wheel_radius_m"] == params.wheel_radius
    assert found["track_width_m"] == params.track_width
    assert len(found["sensor_angles_deg"]) == 8


def test_robustness_script_writes_every_condition(tmp_path):
    (tmp_path / "tiny.toml").write_text(SMALL_ESN_TOML)
    (tmp_path / "tiny_cued.toml").write_text(SMALL_CUED_ESN_TOML)
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "robustness.py"),
         "--robots", str(ROOT / "models" / "robots" / "compact.xml"), "--perturb", "mass=1.5",
         "--sweep", "sensor_noise=0,0.05", "--runs", "1", "--steps", "3000",
         "--closed-loop-steps", "300", "--config", "tiny.toml", "--cued-config",
         "tiny_cued.toml", "--workers", "2",
         "--out", "results/robustness.json", "--rrd", "recordings/robustness.rrd"],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "results" / "robustness.json").read_text())
    names = [c["condition"] for c in report["conditions"]]
    assert names == ["compact", "reference mass=1.5", "sensor_noise=0", "sensor_noise=0.05"]
    for condition in report["conditions"]:
        assert condition["tutor_alternates"] in (True, False)
        assert 0 <= condition["transfer_alternating_runs"] <= 1
        assert condition["open_loop_nrmse_retrained"] > 0
        cued = condition["cued_sequence_accuracy"]
        assert cued["sequence"] == "AABB" and len(cued["per_run"]["retrain"]) == 1
        assert 0.0 <= cued["transfer"] <= 1.0 and 0.0 <= cued["retrain"] <= 1.0
        assert (
            0 <= cued["followed_runs"]["retrain"] <= 1 and len(cued["collisions"]["transfer"]) == 1
        )
    assert (tmp_path / "results" / "robustness.md").read_text().startswith("# Robustness")
    assert (tmp_path / "results" / "robustness_sweep.png").stat().st_size > 1000
    paths = set(RrdReader(tmp_path / "recordings" / "robustness.rrd").store().schema()
                .entity_paths())  # fmt: skip
    assert {"/conditions/c0/transfer/maze/robot", "/conditions/c3/retrain/maze/robot"} <= paths
