"""State transplants: at the stem's entry, is the next loop the reservoir's or the body's?

Decoding cannot tell whether the memory of the coming loop lives in the reservoir or in the
body (an L-bound robot runs through the stem about 6 cm from an R-bound one, so its sensors
tell the loop too). Interventions can. From a closed loop's recorded passages through the
stem (`splitter_cells.stem_crossings`), each run starts at a passage's entry into the stem
(its body pose, `drive_from`) and drives alone until its next decision:

- baseline: the passage's own reservoir state and pose (it should take the passage's loop);
- "state": the reservoir state recorded at the entry of a passage bound for the other loop,
  on this passage's body;
- "body": this passage's reservoir on the body of a passage bound for the other loop (the
  robot placed at that passage's entry pose);
- "reset": the mean of the recorded entry states, on this passage's body.

A transplant's decision follows the reservoir when it is the loop the reservoir's passage
took, the body when it is the loop the body's passage took (the two differ by
construction; a run with no decision follows neither). The reservoir state at a passage's
entry is the one before the ESN reads the entry step's input (the state after step
entry - 1), and every run restarts the noise generator where the model's was, so a
transplant of a passage's own state is its baseline, bit for bit.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from robotmaze.analysis.lesions import drive_from
from robotmaze.analysis.splitter_cells import Crossings
from robotmaze.reservoir.network import Esn
from robotmaze.world.trajectory import DECISION, Trajectory

TRANSPLANT_STEPS = 150  # From the stem's entry past the next decision (about 90 steps).
CONDITIONS = ("state", "body")
# The runs of one (recipient, donor) pair, in the order `transplant` calls `decide`.
RUN_ORDER = ("baseline", "state", "body", "reset")


@dataclasses.dataclass(frozen=True)
class Passage:
    """One pass through the stem, as a transplant reads it.

    Attributes:
      state: (units,) the reservoir state just before the entry step.
      pose: (3,) x [m], y [m], heading [rad] at the entry step.
      next: the loop the passage went on to, "L" or "R".
      step: the entry step in the recorded run.
    """

    state: np.ndarray
    pose: np.ndarray
    next: str
    step: int


@dataclasses.dataclass(frozen=True)
class TransplantRun:
    """One "state" transplant as a recording shows it: another passage's reservoir state
    on this passage's body, driven from the stem's entry.

    Attributes:
      trajectory: the run, its step 0 at the entry (the moment of transplant).
      step: the recipient passage's entry step in the recorded run.
      donor_step: the entry step of the passage whose state was transplanted.
      reservoir_next: the loop the donor passage took: where the reservoir points.
      body_next: the loop the recipient passage took: where the body points.
      taken: the run's first decision ("" if none).
    """

    trajectory: Trajectory
    step: int
    donor_step: int
    reservoir_next: str
    body_next: str
    taken: str


def passages(states: np.ndarray, trajectory: Trajectory, crossings: Crossings) -> list[Passage]:
    """The `Passage` of every crossing that does not start at step 0."""
    return [
        Passage(states[a - 1].copy(), trajectory.pose[a].copy(), str(kind[1]), int(a))
        for a, kind in zip(crossings.start, crossings.kind, strict=True)
        if a > 0
    ]


Decide = Callable[[np.ndarray, np.ndarray], str]  # (state, pose) -> next loop or "".


def closed_loop_decider(
    model: Esn,
    *,
    steps: int = TRANSPLANT_STEPS,
    robot: str | os.PathLike | None = None,
    seed: int = 0,
    logs: list[Trajectory] | None = None,
) -> Decide:
    """A `Decide` that drives `model` alone from (state, pose) for `steps` and returns its
    first decision ("" if none); the noise generator restarts where the model's is now.
    Each run's trajectory is appended to `logs` if given."""
    noise = model.checkpoint()["noise"]

    def decide(state: np.ndarray, pose: np.ndarray) -> str:
        _, log = drive_from(model, state, pose, steps, robot=robot, seed=seed, noise=noise)
        if logs is not None:
            logs.append(log)
        return next((e.label for e in log.events if e.kind == DECISION), "")

    return decide


def pairs(found: Sequence[Passage], runs: int) -> list[tuple[Passage, Passage]]:
    """(recipient, donor) for the first `runs` passages that have a passage bound for the
    other loop: the donor is the nearest such passage after it (else before it)."""
    chosen = []
    for i, recipient in enumerate(found):
        if len(chosen) == runs:
            break
        others = [p for p in (*found[i + 1 :], *reversed(found[:i])) if p.next != recipient.next]
        if others:
            chosen.append((recipient, others[0]))
    return chosen


def transplant(found: Sequence[Passage], runs: int, decide: Decide) -> dict[str, Any]:
    """The baseline, the two transplants and the reset over `runs` passages (see the module
    docstring); `decide` is called for each pair in the order of `RUN_ORDER`.

    Returns:
      JSON-ready: "runs", "follows_reservoir" and "follows_body" over both transplants,
      the same per condition under "state" and "body" (with "decisions": the letters
      taken), "baseline" {"runs", "follows_passage"} and "reset" {"runs",
      "follows_body", "decisions"}.
    """
    chosen = pairs(found, runs)
    counts = {
        c: {"runs": 0, "follows_reservoir": 0, "follows_body": 0, "decisions": ""}
        for c in CONDITIONS
    }
    baseline = {"runs": 0, "follows_passage": 0}
    reset = {"runs": 0, "follows_body": 0, "decisions": ""}
    mean_state = np.mean([p.state for p in found], axis=0) if found else None
    for recipient, donor in chosen:
        baseline["runs"] += 1
        baseline["follows_passage"] += decide(recipient.state, recipient.pose) == recipient.next
        for condition, reservoir, body in (
            ("state", donor, recipient),
            ("body", recipient, donor),
        ):
            letter = decide(reservoir.state, body.pose)
            row = counts[condition]
            row["runs"] += 1
            row["follows_reservoir"] += letter == reservoir.next
            row["follows_body"] += letter == body.next
            row["decisions"] += letter or "-"
        letter = decide(mean_state, recipient.pose)
        reset["runs"] += 1
        reset["follows_body"] += letter == recipient.next
        reset["decisions"] += letter or "-"
    return {
        "runs": sum(counts[c]["runs"] for c in CONDITIONS),
        "follows_reservoir": sum(counts[c]["follows_reservoir"] for c in CONDITIONS),
        "follows_body": sum(counts[c]["follows_body"] for c in CONDITIONS),
        **counts,
        "baseline": baseline,
        "reset": reset,
    }


def first_state_run(
    found: Sequence[Passage], runs: int, logs: Sequence[Trajectory]
) -> TransplantRun | None:
    """The first pair's "state" transplant, from the `logs` a `closed_loop_decider` kept
    while `transplant(found, runs, ...)` ran (None when no pair was run)."""
    chosen = pairs(found, runs)
    if not chosen or len(logs) < len(RUN_ORDER):
        return None
    recipient, donor = chosen[0]
    log = logs[RUN_ORDER.index("state")]
    return TransplantRun(
        trajectory=log,
        step=recipient.step,
        donor_step=donor.step,
        reservoir_next=donor.next,
        body_next=recipient.next,
        taken=next((e.label for e in log.events if e.kind == DECISION), ""),
    )
