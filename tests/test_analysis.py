"""Tests for the reservoir analysis: the next decision is read from the reservoir, not the sensors.

One real model (the `uncued_physics` preset on 50,000 tutor steps, seed 0: the ESN that
alternates in `test_closed_loop.py`) drives a short closed loop; everything else runs on
synthetic inputs. About 45 s on 2 cores, most of it generating the data and training.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import rerun.chunk as rrc

from robotmaze.analysis import reservoir_analysis as analysis
from robotmaze.control import rollout
from robotmaze.errors import UsageError
from robotmaze.reservoir import esn
from robotmaze.reservoir.esn import Esn

CLOSED_LOOP_STEPS = 3_000  # About 8 loops, 8 stem passes, ~350 stem samples.
SYNTHETIC_LOOP_STEPS = 100
SYNTHETIC_DELAY_STEPS = 20  # The synthetic feature announces the next decision this late.


@pytest.fixture(scope="module")
def model_path(physics_model_path):
    """A trained model file that alternates in closed loop (see conftest)."""
    return physics_model_path


@pytest.fixture(scope="module")
def closed_loop(model_path):
    """(trajectory, states, labels) of a short closed loop of the trained model."""
    trajectory, states, env = analysis.collect(
        Esn.load(model_path), CLOSED_LOOP_STEPS, progress=False
    )
    return trajectory, states, analysis.step_labels(trajectory, env.task.layout)


def _synthetic(loops: int = 10) -> tuple[np.ndarray, analysis.StepLabels]:
    """A run with a decision every `SYNTHETIC_LOOP_STEPS` (RLRL...), the last 20 steps
    before each in the stem, and one feature: +1 or -1 for the next decision, switching
    `SYNTHETIC_DELAY_STEPS` after each decision."""
    steps = loops * SYNTHETIC_LOOP_STEPS
    t = np.arange(steps)
    loop_index = (t + 1) // SYNTHETIC_LOOP_STEPS  # Decisions at steps 99, 199, ...
    letters = np.array(["R", "L"])
    next_decision = letters[loop_index % 2]
    next_decision[loop_index == loops] = ""
    loop = np.where(loop_index > 0, letters[(loop_index - 1) % 2], "")
    in_stem = (t + 1) % SYNTHETIC_LOOP_STEPS >= SYNTHETIC_LOOP_STEPS - 20
    since = (t + 1) % SYNTHETIC_LOOP_STEPS
    announced = np.where(since >= SYNTHETIC_DELAY_STEPS, loop_index, loop_index - 1)
    feature = np.where(announced % 2 == 1, 1.0, -1.0)[:, None]
    x = 1.0 + ((t + 1) % SYNTHETIC_LOOP_STEPS - 80) / 20.0  # 1 m to 2 m across the stem.
    labels = analysis.StepLabels(next_decision, loop, loop_index, in_stem, x)
    return feature, labels


def test_labels_follow_the_decision_events(closed_loop):
    trajectory, states, labels = closed_loop
    decisions = [e for e in trajectory.events if e.kind == "decision"]
    assert len(decisions) >= 6 and rollout.alternation_accuracy(trajectory.decisions()) == 1.0
    assert states.shape == (CLOSED_LOOP_STEPS, esn.load_config("uncued_physics").units)
    first, second = decisions[0], decisions[1]
    assert labels.next_decision[first.step - 1] == first.label
    assert labels.next_decision[first.step] == second.label
    assert labels.loop[first.step] == first.label
    assert labels.loop_index[first.step - 1] == 0 and labels.loop_index[first.step] == 1
    assert list(labels.decision_steps()) == [e.step for e in decisions]
    assert (labels.next_decision[decisions[-1].step :] == "").all()


def test_states_decode_the_next_decision_better_than_sensors(closed_loop):
    trajectory, states, labels = closed_loop
    samples = analysis.stem_samples(labels)
    groups, targets = labels.loop_index[samples], labels.next_decision[samples]
    assert samples.size > 250 and np.unique(groups).size >= 6
    score = {
        f"{name}_{source}": analysis.decode(features[samples], targets, groups, classifier=name)
        for source, features in (("states", states), ("sensors", trajectory.ranges))
        for name in analysis.CLASSIFIERS
    }
    assert score["svm_states"] >= 0.95 and score["knn_states"] >= 0.95, score
    assert score["svm_sensors"] <= score["svm_states"] - 0.2, score
    assert score["knn_sensors"] < score["knn_states"], score


def test_pca_separates_the_two_sub_attractors(closed_loop):
    _, states, labels = closed_loop
    result = analysis.pca(states, labels)
    ev = result["explained_variance"]
    assert len(ev) == analysis.PCA_COMPONENTS and ev == sorted(ev, reverse=True)
    assert result["projection"].shape == (CLOSED_LOOP_STEPS, 3)
    assert result["separability"]["pc12_linear_accuracy"] > 0.95
    assert result["separability"]["stem_distance"] > 1.0


def test_pca_refuses_mismatched_inputs():
    feature, labels = _synthetic()
    states = np.hstack([feature, np.random.default_rng(0).normal(size=(len(feature), 4))])
    with pytest.raises(UsageError, match="one row per step"):
        analysis.pca(states[:-1], labels)
    with pytest.raises(UsageError, match="finite"):
        analysis.pca(np.where(states > 2, np.nan, states), labels)
    only_left = analysis.StepLabels(
        np.where(labels.labelled, "L", ""),
        labels.loop,
        labels.loop_index,
        labels.in_stem,
        labels.x,
    )
    with pytest.raises(UsageError, match="both decisions, none of 'R'"):
        analysis.pca(states, only_left)


def test_decode_refuses_mismatched_inputs():
    feature, labels = _synthetic()
    samples = analysis.stem_samples(labels)
    f, y, g = feature[samples], labels.next_decision[samples], labels.loop_index[samples]
    with pytest.raises(UsageError, match="features has 200, labels has 199"):
        analysis.decode(f, y[:-1], g)
    with pytest.raises(UsageError, match="groups has 1"):
        analysis.decode(f, y, g[:1])
    with pytest.raises(UsageError, match="'L' or 'R'"):
        analysis.decode(f, np.where(y == "L", "", y), g)
    with pytest.raises(UsageError, match="none of 'L'"):
        analysis.decode(f, np.full(y.shape, "R"), g)
    with pytest.raises(UsageError, match="at least 2 loops"):
        analysis.decode(f, y, np.zeros_like(g))
    with pytest.raises(UsageError, match="classifier must be"):
        analysis.decode(f, y, g, classifier="forest")
    with pytest.raises(UsageError, match="no samples"):
        analysis.decode(f[:0], y[:0], g[:0])
    assert analysis.decode(f, y, g) == 1.0


def test_time_resolved_measures_when_the_decision_becomes_decodable():
    feature, labels = _synthetic()
    samples = analysis.stem_samples(labels)
    for name in analysis.CLASSIFIERS:
        result = analysis.time_resolved(feature, labels, samples, classifier=name, window_steps=500)
        assert result.window == (500, 1000)
        assert result.decision_steps == [599, 699, 799, 899]  # 999 has no following one.
        assert result.decodable_after == [SYNTHETIC_DELAY_STEPS] * 4
        assert result.decodable_after_steps == SYNTHETIC_DELAY_STEPS
        # Labelled window steps 500..998; wrong: 20 after each decision (19 after step 499).
        wrong = 4 * SYNTHETIC_DELAY_STEPS + SYNTHETIC_DELAY_STEPS - 1
        assert result.accuracy == pytest.approx(1 - wrong / 499)
    with pytest.raises(UsageError, match="one row per step"):
        analysis.time_resolved(feature[:-1], labels, samples)
    with pytest.raises(UsageError, match="step indices"):
        analysis.time_resolved(feature, labels, samples + 10_000)


def test_analyse_writes_results_figures_and_recording(model_path, tmp_path):
    rrd, out, figures = tmp_path / "analysis.rrd", tmp_path / "analysis.json", tmp_path / "fig"
    results = analysis.analyse(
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
    for name in analysis.FIGURES.values():
        assert (figures / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in figures.iterdir()) == sorted(analysis.FIGURES.values())
    paths = {str(p) for p in rrc.RrdReader(rrd).store().schema().entity_paths()}
    assert {
        "/reservoir/pca",
        "/reservoir/pca/current",
        "/decoding/svm_states",
        "/decoding/svm_sensors",
        "/run/maze/predicted",
        "/run/maze/robot",
    } <= paths


def test_analyse_command(model_path, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "analysis.json"
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "analyse", "--model", str(model_path),
         "--steps", "3000", "--out", str(out), "--figures", str(tmp_path), "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "from reservoir states" in result.stdout
    results = json.loads(out.read_text())
    assert results["decoding"]["svm_states"] > results["decoding"]["svm_sensors"]
    missing = subprocess.run(
        [sys.executable, "-m", "robotmaze", "analyse", "--model", str(tmp_path / "no.npz")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert missing.returncode == 2 and "Traceback" not in missing.stderr
