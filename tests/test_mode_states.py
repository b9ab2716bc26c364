"""Where the mode lives: the mode-state analysis on hand-made runs whose answer is known."""

import numpy as np
import pytest

from robotmaze.analysis import mode_states
from robotmaze.analysis.labels import StepLabels
from robotmaze.control import mode_scoring
from robotmaze.world.trajectory import Trajectory

LOOP_STEPS = 50  # Each hand-made loop: 50 steps, the stem its steps 40-48, then the decision.
MODES = "acac" * 4  # 16 decisions, a switch every loop.
DECIDED = "LLRLLRRRRLLRRRLL"  # Each mode: 4 L and 4 R.


def _labels(decided: str) -> StepLabels:
    steps = LOOP_STEPS * len(decided)
    t = np.arange(steps)
    loop_index = (t + 1) // LOOP_STEPS  # Decision k at the last step of loop k.
    letters = np.array([*decided, ""])
    next_decision = letters[np.minimum(loop_index, len(decided))]
    loop = np.where(loop_index >= 1, letters[np.maximum(loop_index - 1, 0)], "")
    in_stem = (t % LOOP_STEPS >= 40) & (t % LOOP_STEPS <= 48)
    return StepLabels(next_decision, loop, loop_index, in_stem, np.zeros(steps))


def _run(
    by_mode: bool, seed: int = 0, uncued_apart: bool = True
) -> tuple[np.ndarray, Trajectory, StepLabels]:
    """States at one of four centres (mode x next decision) or two (the next decision
    alone, `by_mode` False), plus noise (without `uncued_apart`, the two uncued centres
    nearly one); random sensors; the cue of a cued decision lit in the stem before it."""
    rng = np.random.default_rng(seed)
    labels = _labels(DECIDED)
    coming, _ = mode_states.step_modes(labels, MODES)
    centres = {g: rng.normal(size=20) * 4 for g in mode_states.GROUPS}
    if not uncued_apart:
        centres["aR"] = centres["aL"] + 0.3
    keys = [
        f"{c if by_mode else 'a'}{d}" if d else "aL"
        for c, d in zip(coming, labels.next_decision, strict=True)
    ]
    states = np.array([centres[k] for k in keys]) + rng.normal(size=(labels.steps, 20))
    log = Trajectory.empty(labels.steps)
    log.ranges[:] = rng.uniform(size=log.ranges.shape)
    lit = labels.in_stem & (coming == "c")
    log.cues[lit, 0] = labels.next_decision[lit] == "R"
    log.cues[lit, 1] = labels.next_decision[lit] == "L"
    return states, log, labels


def test_step_modes_label_the_coming_decision_and_the_loop_in_progress():
    labels = _labels("LRL")
    coming, previous = mode_states.step_modes(labels, "acc")
    assert (coming[:49] == "a").all() and coming[49] == "c" and (coming[100:149] == "c").all()
    assert coming[149] == ""  # After the last decision: nothing coming.
    assert (previous[:49] == "").all() and previous[49] == "a" and previous[100] == "c"
    with pytest.raises(ValueError, match="as many modes"):
        mode_states.step_modes(labels, "ac")


def test_four_separate_groups_are_found_and_decoded_from_the_states():
    states, log, labels = _run(by_mode=True)
    stretches = mode_scoring.score(MODES, DECIDED, DECIDED, "R")["stretches"]
    found = mode_states.analyse(states, log, labels, MODES, stretches)
    clusters = found.summary["clusters"]
    assert clusters["best_labelling"] == "mode_x_decision"
    silhouette = clusters["silhouette"]
    assert silhouette["mode_x_decision"] > silhouette["decision"]
    assert min(clusters["centroid_distance_over_spread"].values()) > 1.0
    decoding = found.summary["decoding"]
    assert set(decoding) == set(mode_states.QUESTIONS)
    for question in mode_states.QUESTIONS:
        assert decoding[question]["states"] == 1.0, question
    # The inputs tell the mode and the decision where a cue is lit, not the uncued decision.
    assert decoding["mode_in_stem"]["inputs"] == 1.0
    assert decoding["next_decision_cued"]["inputs"] == 1.0
    assert decoding["next_decision_uncued"]["inputs"] < 0.8
    assert decoding["next_decision_uncued"]["labels"] == {"L": 36, "R": 36}
    assert found.projection.shape == (labels.steps, 3) and found.in_stem.sum() == 16 * 9
    assert set(found.groups[labels.labelled]) == set(mode_states.GROUPS)


def test_uncued_states_close_together_make_three_groups_of_what_the_cue_shows():
    states, log, labels = _run(by_mode=True, uncued_apart=False)
    clusters = mode_states.analyse(states, log, labels, MODES, []).summary["clusters"]
    assert clusters["best_labelling"] == "cue_shown"
    assert clusters["centroid_distance_over_spread"]["aL-aR"] < 1.0


def test_a_mode_that_does_not_move_the_states_leaves_two_groups():
    states, log, labels = _run(by_mode=False)
    found = mode_states.analyse(states, log, labels, MODES, [])
    clusters = found.summary["clusters"]
    assert clusters["best_labelling"] == "decision"
    assert clusters["silhouette"]["mode_x_decision"] < clusters["silhouette"]["decision"]
    assert found.summary["decoding"]["mode_cue_dark"]["states"] < 0.8  # Nothing to tell it.
    assert found.summary["decoding"]["next_decision_uncued"]["states"] == 1.0


def test_a_question_with_one_label_only_is_not_measured():
    states, log, labels = _run(by_mode=True)
    found = mode_states.analyse(states, log, labels, "a" * 16, [])
    question = found.summary["decoding"]["next_decision_cued"]
    assert question["samples"] == 0 and question["states"] is None
    assert "loop" in question["not_measured"]
    assert found.summary["clusters"]["silhouette"]["mode"] is None  # One mode only.


def test_switching_counts_the_loops_each_new_stretch_needed():
    # Cued L (right), uncued: L wrong then R right (1 loop), cued R wrong (never settled).
    result = mode_scoring.score("caac", "LLLL", "LLRR", previous="R")
    assert [s["loops_to_follow"] for s in result["stretches"]] == [0, 1, None]
    found = mode_states.switching(result["stretches"])
    assert found["to_alternate"] == {
        "loops_to_follow": [1],
        "histogram": {"1": 1, "never": 0},
        "mean_settled": 1.0,
    }
    assert found["to_cued"]["histogram"] == {"never": 1}
    assert found["to_cued"]["mean_settled"] is None


def test_the_figure_is_a_png(tmp_path):
    states, log, labels = _run(by_mode=True)
    found = mode_states.analyse(states, log, labels, MODES, [])
    path = mode_states.write_figure(found, tmp_path / mode_states.FIGURE_NAME, "hand-made")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
