"""A trained ESN driving alone, and the sequences of loops it is asked for.

`drive` runs one closed loop (no tutor walls) from where training ended; `follow` asks one
model for several sequences, each from the same checkpoint. Experiment 1, experiment 2, the
robustness table and the study all drive through these two functions.

A requested sequence reaches the robot only through the cues. An ESN that takes no cues
(experiments 1 and 2's negative control) therefore drives the same rollout whatever is
asked of it, step for step (tests/test_closed_loop.py), and only the scoring differs: `follow`
drives such a model once and scores that rollout against every sequence (`rescored`).
A rollout driven before can stand in for that one drive: `drive_recorded` returns it as a
`Driven`, which carries what it was driven with, and `follow` checks that before reusing it.

`drive` runs a fixed number of steps and its `alternates` asks for no failure in all of
them. `drive_loops` is the verdict in loops instead (`control.loop_time`): the run is as long
as the body needs for K loops at the pace measured in its own tutor data, and `alternates`
is K loops completed, alternating, with no failure before the K-th ends.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from robotmaze.analysis.labels import signed
from robotmaze.control import loop_time, rollout
from robotmaze.control.esn_policy import drive_alone
from robotmaze.learning.progress import OnSteps, StepProgress
from robotmaze.reservoir.network import Esn
from robotmaze.world.itinerary import (
    RANDOM,
    parse_sequence,
    random_sequence,
    requested_letters,
    sequence_accuracy,
)
from robotmaze.world.trajectory import OFF_COURSE, Trajectory

# SeedSequence stream keys: the training sequence and the test sequences come from
# different streams of the same seed, so a test sequence is never the training one.
_TRAINING_STREAM, _TEST_STREAM = 1, 2


def drives(model_cued: bool, names: Sequence[str], driven: bool = False) -> int:
    """How many closed loops `follow` drives for `names`: one per name for a cued model,
    one in all for an uncued one (none when a `driven` rollout stands in for it)."""
    if model_cued:
        return len(names)
    return 0 if driven or not names else 1


def follows(summary: Mapping[str, Any]) -> bool:
    """Whether a closed loop followed its requested sequence: every decision took the
    requested loop, with no collision and no off-course move."""
    return bool(
        summary["sequence_accuracy"] == 1.0
        and summary["collisions"] == 0
        and summary["off_course"] == 0
    )


def training_sequence(seed: int) -> str:
    """The random loop sequence the tutor walls force in the cued dataset of `seed`."""
    return random_sequence(np.random.SeedSequence([seed, _TRAINING_STREAM]))


def requested_sequence(name: str, run_seed: int) -> str:
    """The L/R letters a sequence name stands for: the letters themselves, or for
    "random" a fresh random sequence drawn from the run's seed."""
    if name.strip().lower() == RANDOM:
        return random_sequence(np.random.SeedSequence([run_seed, _TEST_STREAM]))
    return parse_sequence(name)


def check_sequences(names: Sequence[str]) -> list[str]:
    """The names, validated (letters L/R/A/B, or "random"), duplicates removed.

    Raises:
      UsageError: on an invalid sequence string.
    """
    unique = list(dict.fromkeys(names))
    for name in unique:
        requested_sequence(name, 0)
    return unique


def requested_series(trajectory: Trajectory, sequence: str) -> np.ndarray:
    """(T,) the requested letter at every step as +1 (L, top) or -1 (R, bottom)."""
    letters = np.array([signed(c) for c in sequence])
    decided = np.zeros(trajectory.steps, np.int64)
    for event in trajectory.events:
        if event.kind == "decision":
            decided[event.step + 1 :] += 1
    return letters[decided % len(letters)]


def drive(
    model: Esn,
    start: Sequence[float],
    steps: int,
    *,
    robot: str | None = None,
    perturb: str | None = None,
    seed: int = 0,
    sequence: str = "RL",
    on_steps: OnSteps | None = None,
) -> tuple[dict[str, Any], Trajectory]:
    """Lets a trained ESN drive alone (no tutor walls) from `start`; returns the summary
    (with "alternates": no failure at all) and the rollout. The ESN's state moves on.

    `sequence` is the requested loops: a cued ESN sees them as cues, and the summary's
    `requested` and `sequence_accuracy` score every ESN against them. `on_steps(n)` is
    told the steps driven as they are done (`learning.progress`).
    """
    counter = StepProgress("closed loop", "", steps, 0.0, progress=False, on_steps=on_steps)
    with counter if on_steps is not None else contextlib.nullcontext():
        env, log = drive_alone(
            model,
            steps,
            robot,
            start=start,
            seed=seed,
            sequence=sequence,
            perturb=perturb,
            observer=counter.step if on_steps is not None else None,
        )
    summary = rollout.summarize(env, log, seed=seed)
    summary["alternates"] = summary["first_failure_step"] is None
    return summary, log


def judged_in_loops(
    summary: Mapping[str, Any], log: Trajectory, loops: int, pace: loop_time.LoopTime
) -> dict[str, Any]:
    """A closed loop's summary (`drive`) judged in loops: "loop_verdict" (the
    `loop_time.judge` of its first `loops` loops at the body's `pace`, as a dict) and
    "alternates" that verdict's success. The other keys stay as `drive` gave them."""
    verdict = loop_time.judge(log, loops, pace)
    return {**summary, "alternates": verdict.success, "loop_verdict": verdict.to_dict()}


def drive_loops(
    model: Esn,
    start: Sequence[float],
    pace: loop_time.LoopTime,
    loops: int = loop_time.DEFAULT_LOOPS,
    *,
    max_steps: int | None = None,
    robot: str | None = None,
    perturb: str | None = None,
    seed: int = 0,
    sequence: str = "RL",
    on_steps: OnSteps | None = None,
) -> tuple[dict[str, Any], Trajectory]:
    """`drive` for the steps a body of this `pace` needs for `loops` loops
    (`LoopTime.budget`, at most `max_steps`), judged in loops (`judged_in_loops`).

    `pace` is the body's loop time measured in its tutor data (`loop_time.loop_time` of
    the dataset's `decision_steps`).
    """
    steps = pace.budget(loops)
    if max_steps is not None:
        steps = min(steps, max_steps)
    summary, log = drive(
        model,
        start,
        steps,
        robot=robot,
        perturb=perturb,
        seed=seed,
        sequence=sequence,
        on_steps=on_steps,
    )
    return judged_in_loops(summary, log, loops, pace), log


def follows_in_loops(summary: Mapping[str, Any], log: Trajectory, loops: int) -> bool:
    """`follows` judged in loops: the summary's first `loops` decisions all took the
    requested loop and ended (`judged_in_loops`' "loop_verdict" has an end step), with no
    collision and no off-course move up to the end of the last of them."""
    end = summary["loop_verdict"]["end_step"]
    if end is None:
        return False
    taken, requested = summary["decisions_taken"][:loops], summary["requested"][:loops]
    off_course = any(e.kind == OFF_COURSE and e.step <= end for e in log.events)
    return bool(
        len(taken) == loops
        and taken == requested
        and not log.collisions[: end + 1].any()
        and not off_course
    )


def _weights_digest(model: Esn) -> str:
    """Which trained ESN drove, from where: a digest of its readout weights, its reservoir
    state and its noise generator's state."""
    checkpoint = model.checkpoint()
    digest = hashlib.sha256(np.ascontiguousarray(model.Wout).tobytes())
    digest.update(np.ascontiguousarray(checkpoint["state"]).tobytes())
    digest.update(repr(checkpoint["noise"]).encode())
    return digest.hexdigest()


@dataclasses.dataclass(frozen=True)
class Driven:
    """A closed loop (`drive`) and everything it was driven with, so that it can stand in
    for driving the same model again (`follow`).

    Attributes:
      summary, trajectory: what `drive` returned.
      model: digest of the ESN's readout weights and state when the loop started.
      start, steps, robot, perturb, seed: `drive`'s arguments.
    """

    summary: dict[str, Any]
    trajectory: Trajectory
    model: str
    start: tuple[float, ...] | None
    steps: int
    robot: str | None
    perturb: str | None
    seed: int

    def check(
        self,
        model: Esn,
        start: Sequence[float] | None,
        steps: int,
        *,
        robot: str | None,
        perturb: str | None,
        seed: int,
    ) -> None:
        """Raises ValueError, naming what differs, unless this closed loop is the one
        `drive(model, start, steps, robot=robot, perturb=perturb, seed=seed)` drives
        (`model` in the state it is in now)."""
        wanted = {
            "model": _weights_digest(model),
            "start": None if start is None else tuple(float(v) for v in start),
            "steps": steps,
            "robot": robot,
            "perturb": perturb,
            "seed": seed,
        }
        differ = [key for key, value in wanted.items() if getattr(self, key) != value]
        if differ:
            raise ValueError(f"the closed loop given as driven differs in {', '.join(differ)}")


def drive_recorded(
    model: Esn,
    start: Sequence[float] | None,
    steps: int,
    *,
    robot: str | None = None,
    perturb: str | None = None,
    seed: int = 0,
    on_steps: OnSteps | None = None,
) -> Driven:
    """`drive` (the default sequence), returned with what it was driven with. The ESN's
    state moves on, as with `drive`."""
    digest = _weights_digest(model)
    summary, log = drive(
        model, start, steps, robot=robot, perturb=perturb, seed=seed, on_steps=on_steps
    )
    return Driven(
        summary=summary,
        trajectory=log,
        model=digest,
        start=None if start is None else tuple(float(v) for v in start),
        steps=steps,
        robot=robot,
        perturb=perturb,
        seed=seed,
    )


def rescored(summary: dict[str, Any], sequence: str) -> dict[str, Any]:
    """A closed loop's summary (`drive`) scored against another requested `sequence`
    (parsed letters): its `sequence`, `requested` and `sequence_accuracy` replaced. Only
    right for a model that takes no cues, which the request does not reach."""
    taken = summary["decisions_taken"]
    requested = requested_letters(sequence, len(taken))
    return {
        **summary,
        "sequence": sequence,
        "requested": requested,
        "sequence_accuracy": sequence_accuracy(requested, taken),
    }


def follow(
    model: Esn,
    start: Sequence[float],
    names: Sequence[str],
    seed: int,
    steps: int,
    *,
    robot: str | None = None,
    perturb: str | None = None,
    keep: bool = False,
    prefix: str = "",
    driven: Driven | None = None,
    on_steps: OnSteps | None = None,
    pace: loop_time.LoopTime | None = None,
    loops: int = loop_time.DEFAULT_LOOPS,
) -> tuple[dict[str, dict[str, Any]], dict[str, Trajectory]]:
    """Drives `model` once per requested sequence, each from the same checkpoint
    (independent runs), and puts it back there.

    With the body's `pace` each closed loop is judged in its first `loops` loops instead
    of all its `steps` (`judged_in_loops`, "follows" by `follows_in_loops`); `steps` is
    then best `pace.budget(loops)`. Without it (the default) nothing changes.

    A model that takes no cues drives one rollout for all of them (module docstring), or
    none when `driven` is that rollout (`drive_recorded` of this model from `start` with
    `seed` and these `steps`, `robot` and `perturb`; checked). `on_steps` is told the
    steps driven (`drive`).

    Raises:
      ValueError: when `driven` was driven otherwise (`Driven.check`).

    Returns:
      name -> the closed loop's summary (with "follows", see `follows`), and with
      `keep` "PREFIX/name" -> its rollout (with the requested letter as a series).
    """
    if driven is not None:
        driven.check(model, start, steps, robot=robot, perturb=perturb, seed=seed)
    checkpoint = model.checkpoint()
    summaries, trajectories = {}, {}
    once = None if driven is None else (driven.summary, driven.trajectory)
    for name in names:
        sequence = requested_sequence(name, seed)
        if model.config.cued or once is None:
            model.restore(checkpoint)
            summary, log = drive(
                model,
                start,
                steps,
                robot=robot,
                perturb=perturb,
                seed=seed,
                sequence=sequence,
                on_steps=on_steps,
            )
            if not model.config.cued:
                once = summary, log
        else:
            summary, log = rescored(once[0], sequence), once[1]
        if pace is None:
            summary["follows"] = follows(summary)
        else:
            summary = judged_in_loops(summary, log, loops, pace)
            summary["follows"] = follows_in_loops(summary, log, loops)
        summaries[name] = summary
        if keep:
            series = {**log.series, "requested": requested_series(log, sequence)}
            trajectories[f"{prefix}/{name}"] = dataclasses.replace(log, series=series)
    model.restore(checkpoint)
    return summaries, trajectories
