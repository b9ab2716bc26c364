"""Two modes in one run: stretches of implicit alternation and stretches of cued requests.

A *mode schedule* assigns every decision of a run (the k-th loop entered) to a mode:

- "alternate" (cues off): the loop requested is the one other than the loop actually taken
  last, so the first uncued decision after a cued L asks for R, and after a wrong loop the
  request follows what was taken, not a fixed sequence; the cue band stays dark.
- "cued" (cues on): the loop requested is a letter drawn at random for that decision, and the
  cue band shows it while the robot is in the stem band, as in experiment 2.

The tutor walls force the request in both modes, so a tutor run holds both kinds of loop.
Modes switch only at loop boundaries: the request for decision k is set deep in loop k - 1,
when the walls switch, and stays until decision k is taken.

A schedule is drawn from a spec and a seed (`ModeSchedule.draw`). The spec is a
comma-separated list of stretches `MODE:LOOPS`, MODE `alternate` or `cued`, LOOPS a number
of loops `N` or a range `LO-HI` (drawn uniformly, ends included); the stretches follow one
another in the order given, the list repeated until the run ends. "alternate:2-4,cued:2-4"
(`DEFAULT_SPEC`) alternates 2 to 4 uncued loops with 2 to 4 cued ones. The stretch lengths
and the cued letters come from two streams of the seed, so the same spec and seed always
give the same schedule.

The cued letters may instead come from a named sequence (`draw`'s `sequence`, checked by
`check_cued_sequence`): "random" (`RANDOM`, the default) draws every decision's letter at
random as above; a string of L/R (or A/B) letters such as "ABAB" or "AABB" is read in order
by the cued decisions, the j-th cued decision of the run asking for its j-th letter (the
sequence continues from one cued stretch to the next, and repeats); "runs" (`RUNS`) is a
random sequence made of runs of `RUN_LOOPS` equal letters, the run lengths and the first
letter drawn from a third stream of the seed. A named sequence changes the letters of the
cued decisions only: the uncued ones keep their random letters (used before any loop is
known), and the stretches are the same.

`ModalItinerary` is the `Itinerary` that follows a schedule; `with_modes` puts one in an
environment built by `task.load`.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import numpy as np
from dm_control.rl import control

from robotmaze.errors import UsageError, abbreviate, check_seed
from robotmaze.world.itinerary import LEFT, NUM_CUES, RANDOM, RIGHT, Itinerary, parse_sequence
from robotmaze.world.task import EightMaze

ALTERNATE, CUED = "alternate", "cued"
MODES = (ALTERNATE, CUED)
# One letter per decision in `ModeSchedule.modes`: "a" alternate, "c" cued.
MODE_LETTERS = {ALTERNATE: "a", CUED: "c"}
MODE_NAMES = {letter: mode for mode, letter in MODE_LETTERS.items()}
DEFAULT_SPEC = "alternate:2-4,cued:2-4"
MAX_STRETCH_LOOPS = 1000  # The longest stretch a spec may ask for [loops].
MAX_SPEC_STRETCHES = 100  # Stretches a spec may list.
# The fewest control steps one loop takes (a loop is about 380 at 2 cm per step): a schedule
# drawn for a run of T steps covers T / MIN_LOOP_STEPS decisions, more than the run can take.
MIN_LOOP_STEPS = 200
# SeedSequence stream keys: the stretch lengths and the cued letters come from different
# streams of the seed, and a tutor dataset's schedule (`DATA_STREAM`) from other streams than
# a closed loop's (`TEST_STREAM`), so a test never repeats the training schedule.
_LENGTH_STREAM, _LETTER_STREAM, _RUNS_STREAM = 31, 32, 33
RUNS = "runs"  # The sequence word for random runs of `RUN_LOOPS` equal letters.
RUN_LOOPS = (3, 4)  # The shortest and longest run of such a sequence [loops], ends included.
DATA_STREAM, TEST_STREAM = 0, 1
_STRETCH = re.compile(r"^\s*([a-z]+)\s*:\s*(\d+)\s*(?:-\s*(\d+))?\s*$")


@dataclasses.dataclass(frozen=True)
class StretchSpec:
    """One item of a spec: a mode and how many loops its stretches last (ends included)."""

    mode: str
    min_loops: int
    max_loops: int

    def __str__(self) -> str:
        loops = (
            f"{self.min_loops}"
            if self.min_loops == self.max_loops
            else f"{self.min_loops}-{self.max_loops}"
        )
        return f"{self.mode}:{loops}"


def parse_modes(spec: str) -> tuple[StretchSpec, ...]:
    """The stretches of a spec ("alternate:2-4,cued:2-4", module docstring).

    Raises:
      UsageError: on an empty spec, an unknown mode, or loops that are not whole numbers
        with 1 <= LO <= HI <= `MAX_STRETCH_LOOPS`.
    """
    items = spec.split(",") if spec.strip() else []
    if not items or len(items) > MAX_SPEC_STRETCHES:
        raise UsageError(
            f"mode spec {abbreviate(spec)} must list 1 to {MAX_SPEC_STRETCHES} stretches "
            f"MODE:LOOPS, e.g. {DEFAULT_SPEC}"
        )
    stretches = []
    for item in items:
        match = _STRETCH.match(item.lower())
        if match is None or match.group(1) not in MODES:
            raise UsageError(
                f"mode spec {abbreviate(spec)}: {abbreviate(item.strip())} is not MODE:N or "
                f"MODE:LO-HI with MODE {' or '.join(MODES)}, e.g. {DEFAULT_SPEC}"
            )
        low = int(match.group(2))
        high = int(match.group(3)) if match.group(3) is not None else low
        if not 1 <= low <= high <= MAX_STRETCH_LOOPS:
            raise UsageError(
                f"mode spec {abbreviate(spec)}: {item.strip()} needs 1 <= LO <= HI <= "
                f"{MAX_STRETCH_LOOPS} loops"
            )
        stretches.append(StretchSpec(match.group(1), low, high))
    return tuple(stretches)


def check_cued_sequence(sequence: str) -> str:
    """`sequence` normalised: "random" (`RANDOM`), "runs" (`RUNS`) or its L/R letters.

    Raises:
      UsageError: for anything else (`itinerary.parse_sequence`'s message, naming the words).
    """
    word = sequence.strip().lower()
    if word in (RANDOM, RUNS):
        return word
    try:
        return parse_sequence(sequence)
    except UsageError as error:
        raise UsageError(f"{error} or the words {RANDOM} or {RUNS}") from None


def runs_sequence(seed: int, stream: int, length: int) -> str:
    """`length` letters in runs of `RUN_LOOPS` equal letters, the letter changing at each
    run: the first letter and every run's length drawn from the `_RUNS_STREAM` of `seed`."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, stream, _RUNS_STREAM]))
    letter = LEFT if rng.integers(0, 2) else RIGHT
    letters = ""
    while len(letters) < length:
        letters += letter * int(rng.integers(RUN_LOOPS[0], RUN_LOOPS[1] + 1))
        letter = alternation_request(letter)
    return letters[:length]


def alternation_request(last: str) -> str:
    """The loop an uncued decision asks for after `last` was taken: the other one."""
    return RIGHT if last == LEFT else LEFT


@dataclasses.dataclass(frozen=True)
class ModeSchedule:
    """The mode and the cued letter of every decision of a run.

    Attributes:
      spec: the spec it was drawn from (normalised: "alternate:2-4,cued:2-4").
      seed: the seed it was drawn from.
      modes: one `MODE_LETTERS` letter per decision ("aaacc..."); past its end the
        schedule repeats.
      letters: one L/R letter per decision: what a cued decision asks for (drawn at
        random, or from `sequence`), and an uncued one before any loop is known (drawn
        at random).
      stream: the seed's stream it was drawn from (`DATA_STREAM`, `TEST_STREAM`).
      sequence: where the cued letters come from (`check_cued_sequence`, module docstring).
    """

    spec: str
    seed: int
    modes: str
    letters: str
    stream: int = DATA_STREAM
    sequence: str = RANDOM

    def __post_init__(self) -> None:
        if not self.modes or len(self.modes) != len(self.letters):
            raise ValueError("a schedule needs one mode and one letter per decision")
        if set(self.modes) - set(MODE_NAMES) or set(self.letters) - {LEFT, RIGHT}:
            raise ValueError(f"modes must be {set(MODE_NAMES)} and letters L/R")

    @classmethod
    def draw(
        cls,
        spec: str,
        seed: int,
        decisions: int,
        *,
        stream: int = DATA_STREAM,
        sequence: str = RANDOM,
    ) -> ModeSchedule:
        """The schedule of `decisions` decisions that `spec`, `seed` and `stream` give, its
        cued letters from `sequence` (module docstring).

        Stretch k has the mode of the spec's item k modulo its length and a length drawn
        uniformly from that item's loops; the last stretch is cut at `decisions`.

        Raises:
          UsageError: on a bad spec or sequence.
        """
        stretches = parse_modes(spec)
        sequence = check_cued_sequence(sequence)
        seed = check_seed(seed)
        if decisions < 1:
            raise ValueError("a schedule needs at least one decision")
        lengths = np.random.default_rng(np.random.SeedSequence([seed, stream, _LENGTH_STREAM]))
        modes: list[str] = []
        k = 0
        while len(modes) < decisions:
            item = stretches[k % len(stretches)]
            loops = int(lengths.integers(item.min_loops, item.max_loops + 1))
            modes.extend(MODE_LETTERS[item.mode] * loops)
            k += 1
        drawn = np.random.default_rng(np.random.SeedSequence([seed, stream, _LETTER_STREAM]))
        letters = "".join(LEFT if b else RIGHT for b in drawn.integers(0, 2, size=decisions))
        modes = modes[:decisions]
        if sequence != RANDOM:
            letters = _with_cued_letters(letters, modes, sequence, seed, stream)
        normalised = ",".join(str(s) for s in stretches)
        return cls(normalised, seed, "".join(modes), letters, stream, sequence)

    @classmethod
    def for_steps(
        cls,
        spec: str,
        seed: int,
        steps: int,
        *,
        stream: int = DATA_STREAM,
        sequence: str = RANDOM,
    ) -> ModeSchedule:
        """`draw` for a run of `steps` control steps: more decisions than it can take."""
        return cls.draw(spec, seed, steps // MIN_LOOP_STEPS + 1, stream=stream, sequence=sequence)

    def mode(self, k: int) -> str:
        """The mode ("alternate" or "cued") of decision k (0-based)."""
        return MODE_NAMES[self.modes[k % len(self.modes)]]

    def request(self, k: int, last: str) -> str:
        """The loop decision k asks for when `last` ("" if unknown) was the loop taken before
        it: its drawn letter when cued (or before any loop), else the other loop."""
        if self.mode(k) == CUED or not last:
            return self.letters[k % len(self.letters)]
        return alternation_request(last)

    def requests(self, decided: str, previous: str = "") -> str:
        """The loop requested at each of the decisions `decided`, given the loops actually
        taken before each (`previous` before the first)."""
        lasts = [previous, *decided[:-1]]
        return "".join(self.request(k, last) for k, last in enumerate(lasts[: len(decided)]))

    def stretches(self, decisions: int) -> list[tuple[str, int, int]]:
        """(mode, first decision, loops) of each stretch of the first `decisions`."""
        modes = "".join(self.modes[k % len(self.modes)] for k in range(decisions))
        return [
            (MODE_NAMES[m.group()[0]], m.start(), len(m.group()))
            for m in re.finditer(r"a+|c+", modes)
        ]

    def to_dict(self, decisions: int) -> dict[str, Any]:
        """The schedule as far as a run got (`decisions` taken), JSON-ready: what a dataset's
        metadata stores; "sequence" only when the cued letters are not the random ones."""
        found = {
            "spec": self.spec,
            "seed": self.seed,
            "stream": self.stream,
            "modes": "".join(self.modes[k % len(self.modes)] for k in range(decisions)),
            "letters": "".join(self.letters[k % len(self.letters)] for k in range(decisions)),
            "stretches": [list(s) for s in self.stretches(decisions)],
        }
        if self.sequence != RANDOM:
            found["sequence"] = self.sequence
        return found


def _with_cued_letters(
    letters: str, modes: list[str], sequence: str, seed: int, stream: int
) -> str:
    """`letters` with those of the cued decisions replaced, in order, by `sequence`'s
    (a checked sequence other than "random": L/R letters, or "runs")."""
    cued = [k for k, m in enumerate(modes) if m == MODE_LETTERS[CUED]]
    if sequence == RUNS:
        sequence = runs_sequence(seed, stream, max(len(cued), 1))
    replaced = list(letters)
    for j, k in enumerate(cued):
        replaced[k] = sequence[j % len(sequence)]
    return "".join(replaced)


@dataclasses.dataclass
class ModalItinerary(Itinerary):
    """The itinerary of a run under a mode schedule (module docstring): the request at each
    decision, which the tutor walls force, comes from `schedule` and the loops taken; the
    cue band is lit only before a cued decision. `sequence` is unused.
    """

    schedule: ModeSchedule | None = None

    def __post_init__(self) -> None:
        if self.schedule is None:
            raise ValueError("a ModalItinerary needs a schedule")
        super().__post_init__()

    @property
    def next_mode(self) -> str:
        """The mode of the next decision."""
        return self.schedule.mode(len(self.decisions))

    @property
    def requested(self) -> str:
        last = self.decisions[-1] if self.decisions else self.previous
        return self.schedule.request(len(self.decisions), last)

    @property
    def wall_request(self) -> str:
        """The request: the walls force it in both modes."""
        return self.requested

    def requested_letters(self, count: int) -> str:
        """The letters requested at the first `count` decisions, given those taken (past
        them, as if each request were followed)."""
        decided = "".join(self.decisions[:count])
        letters = self.schedule.requests(decided, self.previous)
        while len(letters) < count:
            last = decided[-1] if decided else self.previous
            letter = self.schedule.request(len(letters), last)
            letters += letter
            decided += letter
        return letters

    def cues(self, x: float, y: float) -> np.ndarray:
        """(2,) the requested letter in the cue band before a cued decision, else dark."""
        if self.next_mode != CUED:
            return np.zeros(NUM_CUES)
        return super().cues(x, y)


class ModalMaze(EightMaze):
    """`EightMaze` whose itinerary follows a mode schedule (`ModalItinerary`).

    `EightMaze.initialize_episode` makes a plain itinerary and primes it, then calls
    `after_step` for the initial state; that first call replaces it with the modal one,
    primed the same way, before any position is read.
    """

    def __init__(self, *args: Any, schedule: ModeSchedule, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.schedule = schedule
        self.itinerary = ModalItinerary(self.layout, schedule=schedule)

    def after_step(self, physics: Any) -> None:
        if self.step_count == -1:  # The episode's initial state (`initialize_episode`).
            self.itinerary = ModalItinerary(self.layout, schedule=self.schedule)
            if self.start is not None:
                self.itinerary.prime(float(self.start[0]), float(self.start[1]), self.start_loop)
        super().after_step(physics)


def with_modes(
    env: control.Environment,
    schedule: ModeSchedule,
    *,
    start_loop: str | None = None,
    time_limit: float = float("inf"),
) -> control.Environment:
    """An environment on `env`'s physics whose task is `env`'s under `schedule`: the same
    robot, maze, tutor walls and cues switches, start, perturbations and random state
    (`env` is not to be used after), episodes of `time_limit` [s]. `start_loop` replaces
    the task's, if given."""
    task = env.task
    modal = ModalMaze(
        task.robot,
        task.layout,
        tutor_walls=task.use_tutor_walls,
        cues=task.use_cues,
        sequence=task.sequence,
        start=task.start,
        perturbations=task.perturbations,
        random=task.random,
        start_loop=task.start_loop if start_loop is None else start_loop,
        schedule=schedule,
    )
    return control.Environment(
        env.physics,
        modal,
        time_limit=time_limit,
        control_timestep=env.control_timestep(),
    )
