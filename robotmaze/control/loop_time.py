"""Success judged in loops, not steps: a body's loop time and the step budget it needs.

A slow body makes fewer loops in a fixed number of control steps than the reference robot
(about 395 steps a loop), so a verdict over a fixed step count asks different bodies for
different amounts of alternation. Here the run length follows the body: its loop time is
measured in its own tutor data (the steps between consecutive decisions, the median, so a
late turn does not move it), and the budget for K loops is the steps to the first decision
plus K + `BUDGET_SLACK_LOOPS` loop times. The verdict counts loops: K loops completed (a
decision followed by a stem pass), alternating, and no failure before the K-th ends.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from robotmaze.control import rollout
from robotmaze.errors import UsageError, check_int
from robotmaze.world.trajectory import Trajectory

DEFAULT_LOOPS = 18  # About the reference robot's loops in the study's 7000 closed-loop steps.
# The reference robot's loop time in its tutor data, about [control steps]: an estimate where
# a body's own is not known yet (a progress bar's plan).
REFERENCE_LOOP_STEPS = 395.0
# Loop times beyond the K asked for: room for the start and a run a little slower than
# the tutor's.
BUDGET_SLACK_LOOPS = 1.0
# No stem pass for this many loop times is a stall: `rollout.STALL_STEPS` (1000) is about
# 2.5 loops of the reference robot (about 395 steps a loop).
STALL_LOOPS = 2.5
MAX_CLOSED_LOOP_STEPS = 30_000  # The longest budget: 18 loops at up to about 1500 steps a loop.


@dataclasses.dataclass(frozen=True)
class LoopTime:
    """A body's pace in the maze, from its tutor data.

    Attributes:
      loop_steps: median control steps from one decision to the next.
      first_decision_step: the step of the first decision (the start's share).
      loops: the decision-to-decision intervals measured.
    """

    loop_steps: float
    first_decision_step: int
    loops: int

    def budget(self, loops: int = DEFAULT_LOOPS) -> int:
        """Control steps for `loops` loops: to the first decision, then `loops` +
        `BUDGET_SLACK_LOOPS` loop times, rounded up."""
        if loops < 1:
            raise UsageError(f"loops must be at least 1, got {loops}")
        return math.ceil(self.first_decision_step + (loops + BUDGET_SLACK_LOOPS) * self.loop_steps)


def loop_time(decision_steps: Sequence[int] | np.ndarray) -> LoopTime:
    """The loop time of a body from the steps of its decisions, in order (a tutor
    dataset's `decision_steps`, a rollout summary's `decision_steps`).

    Raises:
      UsageError: with fewer than two decisions, or steps not increasing.
    """
    steps = np.asarray(decision_steps, dtype=np.int64)
    if steps.ndim != 1 or len(steps) < 2:
        raise UsageError(
            f"a loop time needs at least 2 decisions, got {len(steps.reshape(-1))}: "
            "run the tutor longer on this body"
        )
    intervals = np.diff(steps)
    if np.any(intervals <= 0):
        raise UsageError("decision steps must increase")
    return LoopTime(float(np.median(intervals)), int(steps[0]), len(intervals))


def check_run_length(loops: int | None, max_steps: int) -> None:
    """Checks the options of a judging in loops: `loops` None (judged in steps) or in
    [1, 10,000], `max_steps` in [1, `rollout.MAX_STEPS`].

    Raises:
      UsageError: naming the option out of range.
    """
    if loops is not None:
        check_int(loops, "loops", 1, 10_000)
    check_int(max_steps, "max closed-loop steps", 1, rollout.MAX_STEPS)


def run_length(
    decision_steps: Sequence[int] | np.ndarray,
    steps: int,
    loops: int | None,
    max_steps: int = MAX_CLOSED_LOOP_STEPS,
) -> tuple[int, LoopTime | None]:
    """How long a closed loop on a body runs and the pace it is judged at: `steps` and no
    pace (judged over all its steps) when `loops` is None; else the budget for `loops`
    loops at the pace of the body's tutor data (its `decision_steps`), at most `max_steps`.

    Raises:
      UsageError: when the tutor data has fewer than two decisions (no pace to measure).
    """
    if loops is None:
        return steps, None
    pace = loop_time(decision_steps)
    return min(pace.budget(loops), max_steps), pace


@dataclasses.dataclass(frozen=True)
class LoopVerdict:
    """What a run did within its first `loops_asked` loops.

    Attributes:
      loops_asked: K, the loops the verdict asks for.
      loops_completed: loops entered and left again through the stem (a decision
        followed by a stem pass), over the whole run.
      alternated: whether the first min(K, decisions) decisions alternate L/R.
      failure: the first failure (step, kind) of `rollout.first_failure` that comes
        before the end of the K-th loop (or anywhere, when fewer were completed).
      end_step: the stem pass that ended the K-th loop (None when it did not end).
    """

    loops_asked: int
    loops_completed: int
    alternated: bool
    failure: tuple[int, str] | None
    end_step: int | None

    @property
    def success(self) -> bool:
        """K loops completed, alternating, with no failure before the K-th ended."""
        return self.end_step is not None and self.alternated and self.failure is None

    def to_dict(self) -> dict[str, Any]:
        """The verdict as a results JSON entry: the fields, the failure as its step and
        kind, and `success`."""
        return {
            "loops_asked": self.loops_asked,
            "loops_completed": self.loops_completed,
            "alternated": self.alternated,
            "failure_step": None if self.failure is None else self.failure[0],
            "failure_kind": None if self.failure is None else self.failure[1],
            "end_step": self.end_step,
            "success": self.success,
        }


def stall_steps(pace: LoopTime | None) -> int:
    """No stem pass for this many steps is a stall: `STALL_LOOPS` loop times of the body,
    never fewer than `rollout.STALL_STEPS` (so a fast body is judged as before)."""
    if pace is None:
        return rollout.STALL_STEPS
    return max(rollout.STALL_STEPS, math.ceil(STALL_LOOPS * pace.loop_steps))


def judge(log: Trajectory, loops: int = DEFAULT_LOOPS, pace: LoopTime | None = None) -> LoopVerdict:
    """The verdict in loops on a rollout's trajectory (its events and first failure); with
    the body's `pace`, a stall is judged in its loop times (`stall_steps`)."""
    decisions = [e for e in log.events if e.kind == "decision"]
    passes = [e.step for e in log.events if e.kind == "stem_pass"]
    ends = []  # The stem pass that closes each decision's loop.
    for decision in decisions:
        after = [s for s in passes if s > decision.step]
        if not after:
            break
        ends.append(after[0])
    end_step = ends[loops - 1] if len(ends) >= loops else None
    letters = [d.label for d in decisions[:loops]]
    alternated = all(a != b for a, b in itertools.pairwise(letters))
    failure = rollout.first_failure(log, stall_steps(pace))
    if failure is not None and end_step is not None and failure[0] > end_step:
        failure = None
    return LoopVerdict(loops, len(ends), alternated, failure, end_step)
