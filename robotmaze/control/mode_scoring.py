"""Scoring a run under a mode schedule: each decision against what its mode asked for.

A decision in an uncued ("alternate") stretch is right when it differs from the loop actually
taken before it, whatever mode that loop was in (so the first uncued decision after a cued L
must be R, and after a wrong loop the right one is the other loop, not a fixed sequence's
next letter); the first decision of a run, with no loop known before it, is not scored in an
uncued stretch. A decision in a cued stretch is right when it takes the cued letter.

Per stretch the score says how many loops the run needed to follow the new mode: the number
of decisions at the start of the stretch before the rest of it is all right (0: right from
its first loop; None: its last decision is wrong, so it never settled). Around every switch
(the first decision of a stretch after another) it gives which decisions were right at
offsets `AROUND_SWITCH` from the switch, so a table can show what a switch costs.

How hard a cued stretch is depends on what it asks against the habit of alternating:
`cued_repeats` splits the cued decisions into those that ask for the loop just taken again
(a repeat, against the alternation) and those that ask for the other one.

Pure functions on letter strings: `modes` one letter per decision ("a" alternate, "c" cued,
`world.modes.MODE_LETTERS`), `letters` the cued letter per decision, `decided` the loops
taken.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from robotmaze.world.modes import ALTERNATE, CUED, MODE_LETTERS, MODE_NAMES, alternation_request

AROUND_SWITCH = (-2, -1, 0, 1, 2)  # Decisions around a switch: 0 is the new stretch's first.
RIGHT_MARK, WRONG_MARK, UNSCORED_MARK = "1", "0", "-"


def expected_letters(modes: str, letters: str, decided: str, previous: str = "") -> str:
    """The loop each decision of `decided` should have taken: its cued letter in a cued
    stretch, the other loop than the one taken before it in an uncued one ("-" where no loop
    is known before it: the run's first decision, with `previous` "")."""
    _check(modes, letters, decided, previous)
    expected = []
    for k, last in enumerate([previous, *decided[:-1]][: len(decided)]):
        if modes[k] == MODE_LETTERS[CUED]:
            expected.append(letters[k])
        else:
            expected.append(alternation_request(last) if last else UNSCORED_MARK)
    return "".join(expected)


def marks(modes: str, letters: str, decided: str, previous: str = "") -> str:
    """One mark per decision: "1" right, "0" wrong, "-" not scored (`expected_letters`)."""
    expected = expected_letters(modes, letters, decided, previous)
    return "".join(
        UNSCORED_MARK if e == UNSCORED_MARK else RIGHT_MARK if e == d else WRONG_MARK
        for e, d in zip(expected, decided, strict=True)
    )


def _fraction(scored: Sequence[str]) -> float | None:
    """The fraction of "1" among the scored marks (None if none is scored)."""
    kept = [m for m in scored if m != UNSCORED_MARK]
    return float(np.mean([m == RIGHT_MARK for m in kept])) if kept else None


def loops_to_follow(stretch_marks: str) -> int | None:
    """Decisions at the start of a stretch before all the rest are right: 0 when it is right
    throughout, None when its last scored decision is wrong (it never settled) or none is
    scored."""
    scored = [(k, m) for k, m in enumerate(stretch_marks) if m != UNSCORED_MARK]
    if not scored or scored[-1][1] == WRONG_MARK:
        return None
    wrong = [k for k, m in scored if m == WRONG_MARK]
    return wrong[-1] + 1 if wrong else 0


def score(modes: str, letters: str, decided: str, previous: str = "") -> dict[str, Any]:
    """The switch-aware score of one run (JSON-ready).

    Returns:
      expected, marks: per decision (`expected_letters`, `marks`);
      cued_accuracy, uncued_accuracy: fraction right among the scored decisions of each
        mode (None without any);
      switches: mode changes among the decisions taken;
      stretches: per stretch its mode, first decision, loops, accuracy and
        `loops_to_follow`;
      around_switch: per kind of switch ("to_cued", "to_alternate"), per offset in
        `AROUND_SWITCH`, the fraction right among the switches that reach that offset.
    """
    decisions = len(decided)
    run_modes = modes[:decisions]
    run_marks = marks(modes, letters, decided, previous)
    stretches = []
    for found in re.finditer(r"a+|c+", run_modes):
        first, loops = found.start(), len(found.group())
        part = run_marks[first : first + loops]
        stretches.append(
            {
                "mode": MODE_NAMES[found.group()[0]],
                "first": first,
                "loops": loops,
                "accuracy": _fraction(part),
                "loops_to_follow": loops_to_follow(part),
            }
        )
    around: dict[str, dict[str, float | None]] = {}
    for mode in (CUED, ALTERNATE):
        starts = [s["first"] for s in stretches[1:] if s["mode"] == mode]
        around[f"to_{mode}"] = {
            str(offset): _fraction(
                [run_marks[s + offset] for s in starts if 0 <= s + offset < decisions]
            )
            for offset in AROUND_SWITCH
        }
    by_mode = {
        mode: [m for m, letter in zip(run_marks, run_modes, strict=True) if letter == code]
        for mode, code in MODE_LETTERS.items()
    }
    return {
        "expected": expected_letters(modes, letters, decided, previous),
        "marks": run_marks,
        "cued_accuracy": _fraction(by_mode[CUED]),
        "uncued_accuracy": _fraction(by_mode[ALTERNATE]),
        "switches": max(len(stretches) - 1, 0),
        "stretches": stretches,
        "around_switch": around,
    }


def cued_repeats(modes: str, letters: str, decided: str, previous: str = "") -> dict[str, Any]:
    """The cued decisions that ask for a repeat of the loop taken just before, and how often
    each kind was taken right (JSON-ready; the run's first decision, with no loop known
    before it, counts as neither).

    Returns:
      repeats, alternations: the number of cued decisions of each kind;
      repeat_fraction: repeats among both kinds (None without any);
      repeat_accuracy, alternation_accuracy: fraction right of each kind (None without any).
    """
    _check(modes, letters, decided, previous)
    kinds: dict[str, list[bool]] = {"repeat": [], "alternation": []}
    for k, last in enumerate([previous, *decided[:-1]][: len(decided)]):
        if modes[k] == MODE_LETTERS[CUED] and last:
            kind = "repeat" if letters[k] == last else "alternation"
            kinds[kind].append(decided[k] == letters[k])
    both = len(kinds["repeat"]) + len(kinds["alternation"])
    return {
        "repeats": len(kinds["repeat"]),
        "alternations": len(kinds["alternation"]),
        "repeat_fraction": len(kinds["repeat"]) / both if both else None,
        "repeat_accuracy": float(np.mean(kinds["repeat"])) if kinds["repeat"] else None,
        "alternation_accuracy": (
            float(np.mean(kinds["alternation"])) if kinds["alternation"] else None
        ),
    }


def _check(modes: str, letters: str, decided: str, previous: str) -> None:
    """Raises ValueError unless every decision has a mode and a letter, and all are valid."""
    if len(modes) < len(decided) or len(letters) < len(decided):
        raise ValueError(
            f"{len(decided)} decisions need as many modes and letters, got "
            f"{len(modes)} and {len(letters)}"
        )
    if set(modes) - set(MODE_NAMES) or set(letters + decided + previous) - {"L", "R"}:
        raise ValueError("modes must be a/c letters; letters, decisions and previous L/R")
