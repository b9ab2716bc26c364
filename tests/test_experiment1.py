"""Experiment 1 end to end at small sizes: train, drive with the ESN, the experiment script."""

import functools
import json
import operator
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SMALL_ESN_TOML
from rerun.chunk import RrdReader

from robotmaze.experiments.jobs import run_jobs
from robotmaze.learning import dataset, training
from robotmaze.reservoir.config import load_config
from robotmaze.reservoir.network import Esn

ROOT = Path(__file__).resolve().parent.parent


def _run(*argv, cwd):
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp1")
    (out / "small.toml").write_text(SMALL_ESN_TOML)
    result = _run("-m", "robotmaze", "generate", "--steps", "3600", "--seed", "2",
                  "--out", "data.npz", "--quiet", cwd=out)  # fmt: skip
    assert result.returncode == 0, result.stderr
    result = _run("-m", "robotmaze", "train", "--data", "data.npz", "--config", "small.toml",
                  "--seed", "4", "--out", "model.npz", cwd=out)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "NRMSE" in result.stdout
    return out


def test_trained_esn_beats_a_trivial_baseline(workdir):
    report = json.loads((workdir / "model.json").read_text())
    data = dataset.Dataset.load(workdir / "data.npz")
    test = data.target[report["train_steps"] :]
    baseline = np.sqrt(np.mean((test - data.target[: report["train_steps"]].mean()) ** 2))
    baseline_nrmse = baseline / (test.max() - test.min())
    assert report["open_loop"]["nrmse"] < 0.5 * baseline_nrmse
    assert report["open_loop"]["r2"] > 0.8
    assert report["data_sha256"] == dataset.file_sha256(workdir / "data.npz")


def test_same_seed_same_weights(workdir):
    data = dataset.Dataset.load(workdir / "data.npz")
    config = load_config(workdir / "small.toml")
    a, _ = training.train(data, config, 4)
    b, _ = training.train(data, config, 4)
    c, _ = training.train(data, config, 5)
    np.testing.assert_array_equal(a.Wout, b.Wout)
    assert not np.array_equal(a.Wout, c.Wout)
    # The command, run again, writes the same file. (Not compared with `a`: the ridge solve's
    # last bits depend on the BLAS thread count, which other tests in this process may set.)
    result = _run("-m", "robotmaze", "train", "--data", "data.npz", "--config", "small.toml",
                  "--seed", "4", "--out", "again.npz", cwd=workdir)  # fmt: skip
    assert result.returncode == 0, result.stderr
    np.testing.assert_array_equal(Esn.load(workdir / "again.npz").Wout,
                                  Esn.load(workdir / "model.npz").Wout)  # fmt: skip


def test_esn_rollout_writes_its_summary_and_output(workdir, rerun_env):
    result = _run("-m", "robotmaze", "rollout", "--controller", "esn", "--model", "model.npz",
                  "--steps", "300", "--rrd", "esn.rrd", "--quiet", cwd=workdir)  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads((workdir / "esn.json").read_text())
    for key in ("steps", "collisions", "decisions", "stem_passes", "alternation_accuracy",
                "first_failure_step"):  # fmt: skip
        assert key in summary
    assert summary["controller"] == "esn" and not summary["tutor_walls"]
    # The closed loop starts where training ended.
    start = json.loads((workdir / "model.json").read_text())["closed_loop_start"]
    paths = set(RrdReader(workdir / "esn.rrd").store().schema().entity_paths())
    assert "/series/esn/heading" in paths
    assert len(start) == 3


def test_esn_rollout_needs_a_model(workdir):
    result = _run("-m", "robotmaze", "rollout", "--controller", "esn", cwd=workdir)
    assert result.returncode == 2 and "needs --model" in result.stderr
    result = _run("-m", "robotmaze", "rollout", "--controller", "esn", "--model", "data.npz",
                  cwd=workdir)  # fmt: skip
    assert result.returncode == 2 and "Traceback" not in result.stderr


def test_experiment1_script_writes_the_promised_keys(workdir):
    result = _run(str(ROOT / "scripts" / "experiment1.py"), "--runs", "2", "--data", "data.npz",
                  "--config", "small.toml", "--closed-loop-steps", "150", "--workers", "2",
                  "--out", "results/experiment1.json", "--rrd", "recordings/experiment1.rrd",
                  "--analysis-steps", "0",
                  cwd=workdir)  # fmt: skip
    assert result.returncode == 0, result.stderr
    results = json.loads((workdir / "results" / "experiment1.json").read_text())
    for group, keys in {"open_loop": ("nrmse", "nrmse_std", "r2")}.items():
        for key in keys:
            assert set(results[group][key]) >= {"mean", "var"}
    closed = results["closed_loop"]
    assert closed["runs"] == 2 and len(closed["decisions"]) == 2
    assert 0 <= closed["alternating_runs"] <= 2
    assert results["seeds"] == [0, 1]
    assert results["config"]["units"] == 300
    assert "runs_s" in results["timings"]
    paths = set(RrdReader(workdir / "recordings" / "experiment1.rrd").store().schema()
                .entity_paths())  # fmt: skip
    assert {"/best/maze/robot", "/worst/maze/robot", "/open_loop/prediction", "/results"} <= paths


def test_experiment1_judged_in_loops_drives_the_budget_of_the_datas_pace(workdir):
    """With --loops the closed loop lasts the steps the body needs for K loops at the pace
    of its tutor data, and each run carries its verdict in loops."""
    from robotmaze.control import loop_time

    result = _run("-m", "robotmaze", "experiment1", "--runs", "2", "--data", "data.npz",
                  "--config", "small.toml", "--loops", "1", "--workers", "1",
                  "--out", "loops/experiment1.json", "--rrd", "loops/experiment1.rrd",
                  "--analysis-steps", "0", cwd=workdir)  # fmt: skip
    assert result.returncode == 0, result.stderr
    closed = json.loads((workdir / "loops" / "experiment1.json").read_text())["closed_loop"]
    data = dataset.Dataset.load(workdir / "data.npz")
    assert closed["loops"] == 1
    assert closed["steps"] == loop_time.loop_time(data.decision_steps).budget(1) < 7000
    assert [v["loops_asked"] for v in closed["loop_verdict"]] == [1, 1]
    passed = [v["success"] for v in closed["loop_verdict"]]
    assert closed["alternating_runs"] == sum(passed)
    assert "complete 1 alternating loops" in result.stdout
    report = (workdir / "loops" / "experiment1.md").read_text()
    assert f"runs complete 1 alternating loops (within {closed['steps']} steps" in report


def test_run_jobs_returns_results_in_job_order_and_reports_each():
    seen = []
    jobs = [functools.partial(operator.pow, 2, k) for k in range(6)]
    found = run_jobs(jobs, workers=2, progress=False, on_result=lambda done: seen.append(len(done)))
    assert found == [1, 2, 4, 8, 16, 32]
    assert seen == [1, 2, 3, 4, 5, 6]
