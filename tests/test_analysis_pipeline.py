"""Tests of the reservoir analysis on a real closed loop: the next decision is read from the
reservoir, not the sensors; `analyse` and `robotmaze analyse` write what they found.

One real model (the `uncued_physics` preset on 50,000 tutor steps, seed 0: the ESN that
alternates in `test_closed_loop.py`) drives a short closed loop. About 45 s on 2 cores, most
of it generating the data and training.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import rerun.chunk as rrc

from robotmaze.analysis.collect import collect
from robotmaze.analysis.decoding import CLASSIFIERS, decode
from robotmaze.analysis.figures import FIGURES, MEMORY_FIGURES
from robotmaze.analysis.labels import stem_samples, step_labels
from robotmaze.analysis.pca import PCA_COMPONENTS, pca
from robotmaze.control import rollout
from robotmaze.experiments import analysis_pipeline
from robotmaze.reservoir.config import load_config
from robotmaze.reservoir.network import Esn

CLOSED_LOOP_STEPS = 3_000  # About 8 loops, 8 stem passes, ~350 stem samples.


@pytest.fixture(scope="module")
def model_path(physics_model_path):
    """A trained model file that alternates in closed loop (see conftest)."""
    return physics_model_path


@pytest.fixture(scope="module")
def closed_loop(model_path):
    """(trajectory, states, labels) of a short closed loop of the trained model."""
    trajectory, states, env = collect(Esn.load(model_path), CLOSED_LOOP_STEPS, progress=False)
    return trajectory, states, step_labels(trajectory, env.task.layout)


def test_labels_follow_the_decision_events(closed_loop):
    trajectory, states, labels = closed_loop
    decisions = [e for e in trajectory.events if e.kind == "decision"]
    assert len(decisions) >= 6 and rollout.alternation_accuracy(trajectory.decisions()) == 1.0
    assert states.shape == (CLOSED_LOOP_STEPS, load_config("uncued_physics").units)
    first, second = decisions[0], decisions[1]
    assert labels.next_decision[first.step - 1] == first.label
    assert labels.next_decision[first.step] == second.label
    assert labels.loop[first.step] == first.label
    assert labels.loop_index[first.step - 1] == 0 and labels.loop_index[first.step] == 1
    assert list(labels.decision_steps()) == [e.step for e in decisions]
    assert (labels.next_decision[decisions[-1].step :] == "").all()


def test_states_decode_the_next_decision_better_than_sensors(closed_loop):
    trajectory, states, labels = closed_loop
    samples = stem_samples(labels)
    groups, targets = labels.loop_index[samples], labels.next_decision[samples]
    assert samples.size > 250 and np.unique(groups).size >= 6
    score = {
        f"{name}_{source}": decode(features[samples], targets, groups, classifier=name)
        for source, features in (("states", states), ("sensors", trajectory.ranges))
        for name in CLASSIFIERS
    }
    assert score["svm_states"] >= 0.95 and score["knn_states"] >= 0.95, score
    assert score["svm_sensors"] <= score["svm_states"] - 0.2, score
    assert score["knn_sensors"] < score["knn_states"], score


def test_pca_separates_the_two_sub_attractors(closed_loop):
    _, states, labels = closed_loop
    result = pca(states, labels)
    ev = result["explained_variance"]
    assert len(ev) == PCA_COMPONENTS and ev == sorted(ev, reverse=True)
    assert result["projection"].shape == (CLOSED_LOOP_STEPS, 3)
    assert result["separability"]["pc12_linear_accuracy"] > 0.95
    assert result["separability"]["stem_distance"] > 1.0


def test_analyse_writes_results_figures_and_recording(model_path, tmp_path):
    rrd, out, figures = tmp_path / "analysis.rrd", tmp_path / "analysis.json", tmp_path / "fig"
    results = analysis_pipeline.analyse(
        model_path, steps=CLOSED_LOOP_STEPS, rrd=rrd, out=out, figures_dir=figures, progress=False
    )
    written = json.loads(out.read_text())
    for key in (
        "svm_states",
        "knn_states",
        "svm_sensors",
        "knn_sensors",
        "samples",
        "decodable_after_steps",
    ):
        assert key in written["decoding"], key
    assert set(written["pca"]) >= {"explained_variance", "separability"}
    assert written["decoding"]["svm_states"] == results["decoding"]["svm_states"] >= 0.95
    after = written["decoding"]["decodable_after_steps"]
    assert after is not None and 0 <= after < 400
    for name in FIGURES.values():
        assert (figures / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    drawn = [*FIGURES.values(), *MEMORY_FIGURES.values()]  # The memory is measured by default.
    assert sorted(p.name for p in figures.iterdir()) == sorted(drawn)
    assert results["memory"]["lesion"] and results["memory"]["transplant"]["runs"] == 2
    paths = {str(p) for p in rrc.RrdReader(rrd).store().schema().entity_paths()}
    assert {
        "/reservoir/pca",
        "/reservoir/pca/current",
        "/decoding/svm_states",
        "/decoding/svm_sensors",
        "/run/maze/predicted",
        "/run/maze/robot",
    } <= paths
    # The memory: the strongest splitter cell on the trail, the loadings, one transplant.
    assert {
        "/memory/trail/points",
        "/memory/activity",
        "/memory/transplant/maze/robot",
        "/memory/transplant/maze/moment",
        "/reservoir/splitter_cells",
    } <= paths


def test_analyse_measures_where_the_memory_lives(model_path, tmp_path):
    """The `memory` object at tiny sizes: its keys, and what holds on any model (an
    untouched passage takes its own loop; dose 0 alternates like the model)."""
    out = tmp_path / "analysis.json"
    options = analysis_pipeline.MemoryOptions(
        lesion_doses=(0.0, 0.05),
        lesion_kinds=("splitter", "random"),
        lesion_runs=1,
        lesion_steps=600,
        transplant_runs=1,
    )
    analysis_pipeline.analyse(
        model_path, steps=CLOSED_LOOP_STEPS, out=out, figures_dir=None, progress=False,
        memory=options,
    )  # fmt: skip
    memory = json.loads(out.read_text())["memory"]
    assert {
        "splitter_fraction",
        "prospective_fraction",
        "retrospective_fraction",
        "place_fraction",
        "head_direction_fraction",
        "lesion",
        "transplant",
        "body",
    } <= set(memory)
    assert 0.0 < memory["splitter_fraction"] <= 1.0
    assert memory["prospective_fraction"] is None  # An alternating run repeats no loop.
    assert [(r["kind"], r["dose"]) for r in memory["lesion"]] == [
        ("none", 0.0), ("splitter", 0.05), ("random", 0.05)
    ]  # fmt: skip
    for row in memory["lesion"]:
        assert {"kind", "dose", "runs", "alternating", "interval"} <= set(row)
        assert row["runs"] == 1 and row["units"] == round(row["dose"] * 1400)
    assert memory["lesion"][0]["alternating"] == 1
    transplant = memory["transplant"]
    assert {"runs", "follows_reservoir", "follows_body"} <= set(transplant)
    assert transplant["runs"] == 2 and transplant["baseline"] == {"runs": 1, "follows_passage": 1}
    assert memory["reference"]["p"] == pytest.approx(memory["reference"]["ours_p"], rel=1e-6)
    body = memory["body"]
    for key in ("body", "body_path", "states_without_body"):
        assert 0.0 <= body[f"svm_{key}"] <= 1.0 and 0.0 <= body[f"knn_{key}"] <= 1.0
    assert set(body["lateral_m"]) == {"L", "R"}


def test_analyse_command(model_path, tmp_path):
    out = tmp_path / "analysis.json"
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "analyse", "--model", str(model_path),
         "--steps", "3000", "--out", str(out), "--figures", str(tmp_path), "--quiet",
         "--no-memory"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "from reservoir states" in result.stdout
    results = json.loads(out.read_text())
    assert results["decoding"]["svm_states"] > results["decoding"]["svm_sensors"]
    assert results["memory"] is None
    bad = subprocess.run(
        [sys.executable, "-m", "robotmaze", "analyse", "--model", str(model_path),
         "--lesion-doses", "0.1,2"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 2 and "fractions in [0, 1]" in bad.stderr
    missing = subprocess.run(
        [sys.executable, "-m", "robotmaze", "analyse", "--model", str(tmp_path / "no.npz")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert missing.returncode == 2 and "Traceback" not in missing.stderr


def test_a_model_that_never_takes_both_loops_is_still_shown(tmp_path, capsys):
    """A tiny ESN that fails within its first loop: `analyse` says why it cannot decode and
    still writes the closed loop's summary and its rollout, exit 0."""
    from rerun.chunk import RrdReader

    from robotmaze.cli import main

    (tmp_path / "tiny.toml").write_text(
        'preset = "uncued"\nunits = 200\ntrain_steps = 2500\nwarmup = 300\n'
    )
    data, model = tmp_path / "d.npz", tmp_path / "m.npz"
    assert main(["generate", "--steps", "3000", "--seed", "1", "--out", str(data), "--quiet"]) == 0
    train = ["train", "--data", str(data), "--config", str(tmp_path / "tiny.toml")]
    assert main([*train, "--out", str(model)]) == 0
    out, rrd = tmp_path / "a.json", tmp_path / "a.rrd"
    argv = ["analyse", "--model", str(model), "--steps", "1500", "--out", str(out)]
    assert main([*argv, "--rrd", str(rrd), "--quiet"]) == 0
    results = json.loads(out.read_text())
    assert "needs samples of both decisions" in results["not_analysed"]
    assert results["pca"] is None and results["decoding"] is None and results["memory"] is None
    assert results["closed_loop"]["first_failure_step"] is not None
    assert "/maze/robot" in set(RrdReader(rrd).store().schema().entity_paths())
    assert "not analysed" in capsys.readouterr().out
