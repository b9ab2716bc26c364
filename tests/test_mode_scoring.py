"""The switch-aware score of a run under a mode schedule, on hand-made decision strings."""

import pytest

from robotmaze.control import mode_scoring
from robotmaze.control.mode_scoring import expected_letters, loops_to_follow, marks, score


def test_uncued_decisions_alternate_against_the_loop_actually_taken():
    # Cued L, L, then uncued: the first uncued decision must be R (after the cued L).
    assert expected_letters("ccaa", "LLRR", "LLRL") == "LLRL"
    # A wrong uncued loop moves the request: after R (wrong), the right one is L.
    assert expected_letters("aaaa", "LLLL", "RRLR", previous="L") == "RLLR"
    assert marks("aaaa", "LLLL", "RRLR", previous="L") == "1011"


def test_the_first_uncued_decision_of_a_run_without_a_known_loop_is_not_scored():
    assert marks("aac", "LLR", "LRR") == "-11"
    assert score("aac", "LLR", "LRR")["uncued_accuracy"] == 1.0
    assert marks("aac", "LLR", "LRR", previous="L") == "011"


def test_cued_decisions_follow_their_letters_whatever_came_before():
    assert marks("cccc", "LLRL", "LLRR", previous="L") == "1110"
    result = score("cccc", "LLRL", "LLRR", previous="L")
    assert result["cued_accuracy"] == 0.75
    assert result["uncued_accuracy"] is None
    assert result["switches"] == 0


def test_accuracies_stretches_and_switches():
    modes, letters = "aaaccaa", "RRRLLRR"
    # Uncued R L R (right after previous L), cued L (right) R (wrong: letter L), then uncued
    # after R: must be L (taken: R, wrong), then after R: L (taken: L, right).
    decided = "RLRLRRL"
    result = score(modes, letters, decided, previous="L")
    assert result["marks"] == "1111001"
    assert result["cued_accuracy"] == 0.5
    assert result["uncued_accuracy"] == 0.8
    assert result["switches"] == 2
    stretches = result["stretches"]
    assert [(s["mode"], s["first"], s["loops"]) for s in stretches] == [
        ("alternate", 0, 3),
        ("cued", 3, 2),
        ("alternate", 5, 2),
    ]
    assert [s["loops_to_follow"] for s in stretches] == [0, None, 1]
    around = result["around_switch"]
    assert around["to_cued"] == {"-2": 1.0, "-1": 1.0, "0": 1.0, "1": 0.0, "2": 0.0}
    assert around["to_alternate"]["0"] == 0.0 and around["to_alternate"]["1"] == 1.0
    assert around["to_alternate"]["2"] is None  # No decision that far after it.


def test_only_the_decisions_taken_count():
    result = score("aacc", "LLRR", "RL", previous="L")
    assert result["switches"] == 0 and result["cued_accuracy"] is None


@pytest.mark.parametrize(
    ("stretch", "loops"),
    [("111", 0), ("011", 1), ("0011", 2), ("110", None), ("-1", 0), ("-", None)],
)
def test_loops_to_follow(stretch, loops):
    assert loops_to_follow(stretch) == loops


def test_bad_strings_are_refused():
    with pytest.raises(ValueError, match="as many"):
        mode_scoring.score("a", "L", "LR")
    with pytest.raises(ValueError, match="a/c"):
        mode_scoring.score("ax", "LL", "LR")


def test_cued_decisions_split_into_repeats_and_alternations():
    # Previous R; cued asks R (repeat, taken R: right), L (alternation after R, taken R:
    # wrong), then uncued (ignored), then cued R after L (alternation, taken R: right).
    found = mode_scoring.cued_repeats("ccac", "RLLR", "RRLR", previous="R")
    assert found == {
        "repeats": 1,
        "alternations": 2,
        "repeat_fraction": 1 / 3,
        "repeat_accuracy": 1.0,
        "alternation_accuracy": 0.5,
    }
    # The first decision, with no loop known before it, is neither kind.
    unknown = mode_scoring.cued_repeats("cc", "LL", "LR")
    assert (unknown["repeats"], unknown["alternations"]) == (1, 0)
    assert unknown["repeat_accuracy"] == 0.0
    assert mode_scoring.cued_repeats("aa", "LL", "LR")["repeat_fraction"] is None
