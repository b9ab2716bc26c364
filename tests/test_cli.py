"""`robotmaze rollout` end to end: a real rollout, a real .rrd read back, a JSON summary."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from robotmaze.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent

STEPS = 900  # Two loops and a bit.


@pytest.fixture(scope="module")
def rollout_files(tmp_path_factory):
    out = tmp_path_factory.mktemp("rollout")
    result = subprocess.run(
        [
            sys.executable, "-m", "robotmaze", "rollout", "--controller", "tutor",
            "--steps", str(STEPS), "--seed", "1", "--rrd", str(out / "tutor.rrd"),
            "--summary", str(out / "summary.json"),
        ],
        capture_output=True,
        text=True,
        cwd=out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return out, result


def test_summary_has_the_promised_keys(rollout_files):
    out, _ = rollout_files
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == STEPS
    assert summary["collisions"] == 0
    assert summary["decisions"] == "RL"
    assert summary["stem_passes"] == 3
    assert not list(out.glob(".*tmp")) and not list(out.glob(".tutor.rrd.*"))


def test_recording_verifies_and_has_the_entities(rollout_files, rerun_env):
    out, _ = rollout_files
    rrd = out / "tutor.rrd"
    verify = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
        env=rerun_env,
    )
    assert verify.returncode == 0, verify.stderr
    reader = RrdReader(rrd)
    paths = set(reader.store().schema().entity_paths())
    for expected in (
        "/maze/walls",
        "/maze/robot",
        "/maze/robot/rays",
        "/maze/tutor_walls/tutor_right_up",
        "/sensors",
        "/commands/wheels",
        "/events/stem_passes",
        "/events/decisions",
        "/description",
    ):
        assert expected in paths, sorted(paths)
    assert reader.blueprints(), "the recording has no default blueprint"


def test_progress_bar_and_paths_are_reported(rollout_files):
    _, result = rollout_files
    assert "tutor:" in result.stderr and "step" in result.stderr  # tqdm's bar.
    assert "tutor.rrd" in result.stdout and "summary.json" in result.stdout


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["rollout", "--sequence", "LXR"], "sequence 'LXR' has 'X'"),
        (["rollout", "--steps", "0"], "expected a number >= 1"),
        (["rollout", "--controller", "dance"], "invalid choice"),
        (["rollout", "--connect", "rerun+http://"], "empty host"),
        (["rollout", "--connect", "rerun+http://[::1"], "invalid IPv6 address"),
        (["rollout", "--connect", "rerun+http://127.0.0.1:99999/proxy"], "invalid port"),
        (["rollout", "--connect", "rerun://x y"], "invalid international domain name"),
        (["rollout", "--connect", "99999"], "expected a port in [1, 65535]"),
        (["rollout", "--serve", "99999"], "expected a port in [1, 65535]"),
    ],
)
def test_bad_options_exit_2(argv, message, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", *argv], capture_output=True, text=True, cwd=tmp_path
    )
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not (tmp_path / "recordings").exists()


def test_running_out_of_memory_is_one_line_saying_how_much_and_what_to_lower(
    tmp_path, monkeypatch, capsys
):
    """A real numpy MemoryError (an array far larger than any machine) from inside `train`."""
    import numpy as np

    from robotmaze import cli
    from robotmaze.learning import training  # What `train` calls, when it runs.

    def too_large(*args, **kwargs):
        return np.ones((10**7, 10**7))

    monkeypatch.setattr(training, "train_file", too_large)
    argv = ["train", "--data", str(tmp_path / "d.npz"), "--out", str(tmp_path / "m.npz")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("robotmaze train: error: out of memory")
    assert "728. TiB" in err and "units" in err, err


def test_the_open_with_hint_quotes_a_path_with_spaces(tmp_path):
    rrd = tmp_path / "my runs" / "a b.rrd"
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "rollout", "--steps", "20", "--quiet", "--rrd",
         str(rrd)],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert f"(open with: rerun '{rrd}')" in result.stdout


def test_experiment_commands_keep_the_scripts_flags_and_defaults():
    parser = build_parser()
    one = parser.parse_args(["experiment1"])
    assert (one.runs, one.steps, one.closed_loop_steps, one.analysis_steps) == (
        50, 50_000, 7_000, 7_200
    )  # fmt: skip
    assert (one.config, one.seed, one.data, str(one.out), str(one.rrd)) == (
        "uncued_blend", 0, None, "runs/experiment1.json", "recordings/experiment1.rrd"
    )  # fmt: skip
    two = parser.parse_args(["experiment2"])
    assert (two.runs, two.closed_loop_steps, two.config) == (10, 7_000, "cued_physics")
    assert two.sequences == ["ABAB", "AABB", "AABAABBBABBAABAB", "random"]
    assert two.control_sequences == ["AABB", "random"]
    assert parser.parse_args(["experiment2", "--control-sequences"]).control_sequences == []
    rob = parser.parse_args(["robustness"])
    assert (rob.runs, rob.closed_loop_steps, rob.cued_sequence) == (2, 4_000, "AABB")
    assert rob.perturb == ["friction=0.5", "wheel_gain=0.9"]
    assert rob.sweep == "sensor_noise=0,0.01,0.02,0.04,0.08"
    assert [Path(r).name for r in rob.robots] == ["compact.xml", "heavy.xml", "reference.xml"]
    assert one.workers == two.workers == rob.workers == (os.cpu_count() or 1)


@pytest.mark.parametrize("script", ["experiment1", "experiment2", "robustness"])
def test_scripts_are_the_cli(script):
    """The scripts parse nothing themselves: the CLI's integer check answers."""
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / f"{script}.py"), "--runs", "0"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 2 and "expected a number >= 1, got 0" in result.stderr
    assert f"robotmaze {script}" in result.stderr and "Traceback" not in result.stderr
    assert len((ROOT / "scripts" / f"{script}.py").read_text().splitlines()) < 20


# Figures are outputs like the others: they follow --out, and are checked before any work.


def _robotmaze(argv, cwd):
    return subprocess.run(
        [sys.executable, "-m", "robotmaze", *argv],
        capture_output=True, text=True, cwd=cwd, timeout=120,
    )  # fmt: skip


def test_analyse_figures_follow_out_and_are_checked_first(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "analysis_pca.png").mkdir(parents=True)  # Where the default figure goes.
    result = _robotmaze(
        ["analyse", "--model", "missing.npz", "--out", str(elsewhere / "a.json")], tmp_path
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"output {elsewhere / 'analysis_pca.png'} is a directory" in result.stderr
    assert not (tmp_path / "runs").exists()  # Nothing under the working directory.
    parsed = build_parser().parse_args(["analyse", "--model", "m.npz"])
    assert (parsed.out, parsed.figures) == ("runs/analysis.json", None)  # git-ignored


@pytest.mark.parametrize(
    ("argv", "clash"),
    [
        (["analyse", "--model", "m.npz", "--figures", "FILE"], "FILE is not a directory"),
        (["study", "--out", "r/s.json", "--figures", "FILE"], "FILE is not a directory"),
        (["study", "--out", "FILE.json"], "FILE is not a directory"),  # Default: FILE/.
    ],
)
def test_a_figure_folder_that_is_a_file_is_refused_before_any_work(tmp_path, argv, clash):
    (tmp_path / "FILE").write_text("not a folder\n")
    result = _robotmaze([*argv, "--quiet"], tmp_path)
    assert result.returncode == 2 and clash in result.stderr, result.stderr
    assert result.stderr.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FILE"]


def test_a_rollouts_description_puts_its_numbers_first():
    """The description panel is small: the run's numbers (the console's two lines) come
    right under the title, before the text about the views and the table of every key."""
    from robotmaze.cli import tools

    summary = {"controller": "tutor", "robot": "reference", "steps": 3000, "collisions": 0,
               "decisions": "RLRLRLR", "decisions_taken": "RLRLRLRL", "requested": "RLRLRLRL",
               "sequence_accuracy": 1.0, "decision_steps": [1, 2]}  # fmt: skip
    text = tools._describe(summary)
    lines = [line for line in text.splitlines() if line]
    assert lines[0] == "# robotmaze rollout: tutor on reference"
    assert lines[1].startswith("3,000 steps, 0 collisions, 8 decisions: RLRLRLRL")
    assert lines[2].startswith("requested RLRLRLRL: 8 of 8 decisions as requested")
    assert lines[3].startswith("The robot drives") and "| steps | 3000 |" in text
    assert "decision_steps" not in text
