"""The study as one command: a tiny `robotmaze study` runs end to end, and its report has
every row of the paper's results table and every key the report needs.

Tiny: one uncued and one cued ESN (the real presets, on the session's 50,000-step
datasets), 1,500 closed-loop steps per run; about a minute on 2 cores.
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import rerun.chunk as rrc

from robotmaze.analysis import lesions
from robotmaze.cli import build_parser
from robotmaze.errors import UsageError
from robotmaze.experiments import experiment2, paper, study, study_report

RERUN_CLI = str(Path(sys.executable).with_name("rerun"))


@pytest.fixture(scope="module")
def tiny_study(tutor_data_50k, cued_data_50k, tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    tutor_data_50k.save(root / "uncued.npz")
    cued_data_50k.save(root / "cued.npz")
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "study", "--data", str(root / "uncued.npz"),
         "--cued-data", str(root / "cued.npz"), "--runs", "1", "--cued-runs", "1",
         "--closed-loop-steps", "1500", "--analysis-steps", "1500", "--workers", "1",
         "--out", str(root / "results" / "study.json"), "--rrd", str(root / "study.rrd"),
         "--figures", str(root / "figures")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return root, result.stdout


def test_report_has_every_row_of_the_papers_table(tiny_study):
    root, stdout = tiny_study
    report = json.loads((root / "results" / "study.json").read_text())
    # The memory's rows follow the paper's, beside the splitter-cell paper's method.
    assert [row["key"] for row in report["rows"]] == [*paper.ROWS, *study_report.ANCHOR_ROWS]
    for row in report["rows"]:
        assert row["paper"] and row["ours"] and row["note"], row
    e1, e2, a = report["experiment1"], report["experiment2"], report["analysis"]
    assert set(e1["open_loop"]) >= {"nrmse", "nrmse_std", "r2"}
    assert e1["closed_loop"]["runs"] == 1 and e1["closed_loop"]["steps"] == 1500
    # Both rows of the uncued closed loop: the default training and the paper's.
    e1_paper = report["experiment1_paper"]
    assert e1_paper["closed_loop"]["runs"] == 1 and e1_paper["closed_loop"]["steps"] == 1500
    assert e1["config"]["target"] == "heading_and_turn"
    assert e1_paper["config"]["target"] == "heading"
    assert set(e2["sequences"]) == set(experiment2.DEFAULT_SEQUENCES)
    assert set(e2["uncued_control"]) == set(experiment2.DEFAULT_CONTROL_SEQUENCES)
    for table in (e2["sequences"], e2["uncued_control"]):
        for row in table.values():
            assert row["accuracy"] is None or 0.0 <= row["accuracy"] <= 1.0
    assert {"svm_states", "knn_states", "svm_sensors", "knn_sensors"} <= set(a["decoding"])
    assert a["pca"]["separability"]["pc12_linear_accuracy"] > 0.5
    assert all(Path(f).is_file() for f in a["figures"])
    assert report["size"]["name"] == "custom" and report["timings"]["total_s"] > 0
    memory = a["memory"]
    assert memory["sizes"] == {
        "lesion_doses": [0.0, 0.1], "lesion_runs": 2, "lesion_steps": 800, "lesion_refit": False,
        "transplant_runs": 2, "transplant_steps": 150, "forced_steps": 0,
    }  # fmt: skip
    # A splitter lesion needs the test's ranking: 1,500 steps may have too few crossings.
    kinds = ("splitter", "random", "readout") if memory["splitter_fraction"] is not None else (
        "random", "readout")  # fmt: skip
    lesioned = [(r["kind"], r["dose"]) for r in memory["lesion"]]
    assert lesioned == [("none", 0.0), *((kind, 0.1) for kind in kinds)]
    assert "splitter_cells" not in memory["cells"]  # The unit lists stay out of the report.
    transplants = next(row for row in report["rows"] if row["key"] == "transplants")
    t = memory["transplant"]
    assert f"the reservoir {t['follows_reservoir']}/{t['runs']} [" in transplants["ours"]
    markdown = (root / "results" / "study.md").read_text()
    for title in (row.title for row in (*paper.ROWS.values(), *study_report.ANCHOR_ROWS.values())):
        assert title in markdown and title in stdout
    assert "Chaix-Eichel et al." in markdown
    # Set beside the committed report (`--compare-with`'s default).
    assert "| reference run |" in markdown


def test_recording_has_both_experiments_and_the_report(tiny_study, rerun_env):
    root, _ = tiny_study
    path = root / "study.rrd"
    verify = subprocess.run(
        [RERUN_CLI, "rrd", "verify", str(path)], env=rerun_env, capture_output=True, text=True
    )
    assert verify.returncode == 0, verify.stderr
    reader = rrc.RrdReader(path)
    assert len(reader.blueprints()) == 1
    entities = set(reader.store().schema().entity_paths())
    assert {
        "/experiment1/run/maze/robot",
        "/experiment1/run/maze/robot/rays",
        "/experiment1/run/sensors",
        "/experiment1/reservoir/pca/current",
        "/experiment1/decoding/svm_states",
        "/experiment1/open_loop/ESN",
        "/experiment1/open_loop/tutor",
        "/experiment2/cued/random/maze/cue",
        "/experiment2/cued/AABB/series/requested",
        "/experiment2/uncued/AABB/maze/robot",
        "/results",
    } <= entities


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--cued-config", "uncued"], "a cued one with 10"),
        (["--steps", "1000"], "nothing to test"),
        (["--data", "missing.npz"], "missing.npz"),
        (["--compare-with", "missing.json"], "cannot read the report to compare with"),
    ],
)
def test_bad_input_is_one_line_and_status_2(args, message, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "study", *args, "--out", str(tmp_path / "s.json")],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
        env={**os.environ},
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and message in result.stderr, result.stderr
    assert not (tmp_path / "s.json").exists()


def test_quick_and_full_are_read():
    parser = build_parser()
    assert parser.parse_args(["study"]).size == "quick"
    assert parser.parse_args(["study", "--quick"]).size == "quick"
    assert parser.parse_args(["study", "--full"]).size == "full"
    assert (
        parser.parse_args(["study"]).memory
        and not parser.parse_args(["study", "--no-memory"]).memory
    )
    assert study.SIZES["full"].uncued_runs == study.SIZES["full"].cued_runs == 50
    assert (study.SIZES["quick"].uncued_runs, study.SIZES["quick"].cued_runs) == (4, 2)


def test_study_size_takes_names_not_positions():
    with pytest.raises(TypeError):
        study.StudySize("quick", 50_000, 4, 2, 7_000, 7_200)
    with pytest.raises(UsageError, match="cued_runs must be >= 1"):
        study.StudySize(
            name="x", steps=1, uncued_runs=1, cued_runs=0, closed_loop_steps=1, analysis_steps=1
        )


def test_the_options_give_the_size_and_its_overrides():
    assert study.Options().study_size() == study.SIZES["quick"]
    custom = study.Options(size="full", runs=3).study_size()
    assert (custom.name, custom.uncued_runs, custom.cued_runs) == ("custom", 3, 50)
    with pytest.raises(UsageError, match="unknown study size 'huge'"):
        study.Options(size="huge").study_size()


def test_the_papers_numbers_are_quoted_from_one_table():
    rows = paper.ROWS
    assert rows["open_loop_uncued"].claim == (
        "NRMSE 0.0171 (var 5.4e-6), R2 0.9962 (var 1.0e-6), 50 runs"
    )
    assert rows["open_loop_cued"].claim == (
        "NRMSE 0.0050 (var 1.2e-7), R2 0.9997 (var 2.0e-9), 50 runs"
    )
    assert rows["decoding_states"].claim == "SVM 1.0, KNN 1.0"
    assert rows["decoding_sensors"].claim == "SVM 0.57, KNN 0.43"
    assert paper.UNCUED_OPEN_LOOP.markdown_rows() == [
        "| paper, mean over 50 runs | 0.0171 | - | 0.9962 |",
        "| paper, variance | 5.4e-06 | - | 1.0e-06 |",
    ]
    assert paper.CUED_OPEN_LOOP.markdown_rows(blank_columns=1)[1] == (
        "| paper, variance | 1.2e-07 | - | 2.0e-09 | - |"
    )
    assert paper.UNCUED_OPEN_LOOP.to_dict()["nrmse"] == {"mean": 0.0171, "var": 5.4466e-06}


def test_the_papers_row_is_experiment_1_when_the_configs_are_one():
    """`--paper-config` equal to `--uncued-config`: experiment 1's runs are the paper's row,
    not trained a second time (nothing is trained here: no dataset is even given)."""
    size = study.SIZES["quick"]
    same = study._configs("uncued_physics", "cued_physics", "uncued_physics")
    uncued = [object()]
    runs, failed = study._paper_method(size, same, None, uncued, study._Progress(False))
    assert runs is uncued and failed == []


def test_the_benchmark_counts_the_work_of_a_real_report(tiny_study):
    """`scripts/benchmark.py`'s study floor reads a study report: each ESN's dataset and
    closed loops (one per uncued ESN, one per sequence per cued ESN), the analysis."""
    spec = importlib.util.spec_from_file_location(
        "benchmark", Path(__file__).parents[1] / "scripts" / "benchmark.py"
    )
    benchmark = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(benchmark)
    root, _ = tiny_study
    report = json.loads((root / "results" / "study.json").read_text())
    work = benchmark.study_work(report)
    data, closed, sequences = 50_000, 1_500, len(experiment2.DEFAULT_SEQUENCES)
    assert work == {
        "reservoir_steps": 2 * (data + closed) + (data + sequences * closed) + 1_500,
        "physics_steps": 2 * data + 2 * closed + sequences * closed + 1_500,
        "ridge_solves": 3,
    }
    assert report["workers"] == 1


def _committed_report():
    return json.loads((Path(__file__).parents[1] / "results" / "study.json").read_text())


def test_the_report_names_the_robot_it_ran():
    from robotmaze.experiments import study_report

    report = _committed_report()
    assert "MuJoCo physics, the reference robot." in study_report.markdown(report)
    heavy = study_report.markdown({**report, "robot": "heavy"})
    assert "the robot `heavy`" in heavy and "the reference robot" not in heavy


def test_the_report_sets_the_reference_run_beside_ours():
    from robotmaze.experiments import study_report

    report, reference = _committed_report(), _committed_report()
    reference["rows"][0] = {**reference["rows"][0], "ours": "REFERENCE NUMBERS"}
    table = study_report.markdown(report, reference)
    assert "| reference run |" in table and "REFERENCE NUMBERS" in table
    assert "| reference run |" not in study_report.markdown(report)


def test_the_open_loop_note_follows_what_was_measured():
    from robotmaze.experiments import study_report

    e1 = _committed_report()["experiment1_paper"]
    assert e1["config"]["target"] == "heading"
    better = {**e1, "open_loop": {**e1["open_loop"], "nrmse": {"mean": 0.001, "var": 0.0}}}
    worse = {**e1, "open_loop": {**e1["open_loop"], "nrmse": {"mean": 0.5, "var": 0.0}}}
    assert "at or below the paper's" in study_report._open_loop_uncued(better)[1]
    assert "is above the paper's" in study_report._open_loop_uncued(worse)[1]
    assert "does not close the loop" not in study_report._open_loop_uncued(worse)[1]


def test_the_memory_is_sized_by_the_study_size():
    """Quick: a control and one dose of each unit set, not refitted; full: the whole
    dose-response, refitted on the analysed model's own data, and the forced run."""
    data = object()
    quick, full = study.memory_options("quick", data), study.memory_options("full", data)
    assert quick.lesion_doses == (0.0, 0.1) and quick.lesion_data is None
    assert quick.forced_steps == 0 and quick.transplant_runs == 2
    assert full.lesion_doses == lesions.LESION_DOSES and full.lesion_data is data
    assert full.forced_steps > 0 and full.lesion_runs > quick.lesion_runs
    assert study.memory_summary(None, quick) is None


def _with_memory(report, lesion, transplant):
    """The committed report with a memory object of the given lesion rows and transplants."""
    memory = {
        "splitter_fraction": 0.25, "prospective_fraction": None, "retrospective_fraction": None,
        "place_fraction": 0.1, "head_direction_fraction": 0.05, "fractions_from": "closed loop",
        "cells": {"units": 1400, "crossings": {"LR": 9, "RL": 9}},
        "lesion": lesion, "transplant": transplant, "sizes": {"lesion_steps": 800},
    }  # fmt: skip
    return {**report, "analysis": {**report["analysis"], "memory": memory}}


def _transplant(reservoir, body, runs):
    from robotmaze.experiments.run_statistics import wilson_interval

    half = {"runs": runs // 2, "follows_reservoir": reservoir // 2, "follows_body": body // 2}
    return {
        "runs": runs, "follows_reservoir": reservoir, "follows_body": body,
        "follows_reservoir_interval": list(wilson_interval(reservoir, runs)),
        "follows_body_interval": list(wilson_interval(body, runs)),
        "state": half, "body": half,
        "baseline": {"runs": runs // 2, "follows_passage": runs // 2},
        "reset": {"runs": runs // 2, "follows_body": 0, "decisions": ""},
    }  # fmt: skip


def _lesion(kind, alternating, runs):
    from robotmaze.experiments.run_statistics import wilson_interval

    return {"kind": kind, "dose": 0.1, "refit": False, "runs": runs, "alternating": alternating,
            "interval": list(wilson_interval(alternating, runs))}  # fmt: skip


def test_the_memory_rows_read_what_was_measured():
    report = _committed_report()
    clear = _with_memory(
        report, [_lesion("splitter", 0, 20), _lesion("random", 20, 20)], _transplant(20, 0, 20)
    )
    rows = {row["key"]: row for row in study_report.rows(clear)}
    assert list(rows)[-3:] == list(study_report.ANCHOR_ROWS)
    assert rows["splitter_cells"]["ours"].startswith("splitter 0.250 of 1400 units")
    assert "p = 0.0001" in rows["splitter_cells"]["paper"]
    assert "the alternation needs them" in rows["lesions"]["note"]
    assert "splitter 10% 0/20 [0.00, 0.16]" in rows["lesions"]["ours"]
    assert "the memory is in the reservoir" in rows["transplants"]["note"]
    body = _with_memory(report, [_lesion("splitter", 1, 2)], _transplant(0, 20, 20))
    rows = {row["key"]: row for row in study_report.rows(body)}
    assert "the body carries the memory" in rows["transplants"]["note"]
    small = _with_memory(
        report, [_lesion("splitter", 1, 2), _lesion("random", 2, 2)], _transplant(1, 1, 2)
    )
    rows = {row["key"]: row for row in study_report.rows(small)}
    assert "do not differ beyond their intervals" in rows["lesions"]["note"]
    assert "not told apart" in rows["transplants"]["note"]
    assert "Chaix-Eichel et al." in study_report.markdown({**small, "rows": list(rows.values())})
    # Without the memory (--no-memory): the paper's rows alone.
    without = {**report, "analysis": {**report["analysis"], "memory": None}}
    without["rows"] = study_report.rows(without)
    assert [row["key"] for row in without["rows"]] == list(paper.ROWS)
    assert "Chaix-Eichel" not in study_report.markdown(without)


def test_a_study_judged_in_loops_says_so_in_every_closed_loop_row():
    """With `--loops` the report's size line, experiment 1's rows and experiment 2's row
    say the loops the closed loops were judged in, not a fixed number of steps."""
    report = _committed_report()
    for part in ("experiment1", "experiment1_paper"):
        report[part]["closed_loop"] = {**report[part]["closed_loop"], "loops": 18, "steps": 9000}
    report["experiment2"] = {**report["experiment2"], "loops": 18, "steps": 9100}
    report["rows"] = study_report.rows(report)
    text = study_report.markdown(report)
    assert "closed loops judged in 18 loops at the pace of the tutor data" in text
    assert "complete 18 alternating loops (within 9000 steps" in text
    assert "judged in their first 18 decisions (the cued ESN's runs: 9100 steps" in text
    assert "alternate for 9000 steps" not in text
    options = study.Options(loops=18)
    assert options.loops == 18 and options.max_closed_loop_steps == 30_000
    with pytest.raises(UsageError, match="loops"):
        study.Options(loops=0)
