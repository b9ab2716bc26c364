"""Mode schedules and the mixed tutor datasets: schedule, labels, cues and tutor walls."""

import re
import subprocess
import sys

import numpy as np
import pytest

from robotmaze.control import mode_scoring
from robotmaze.errors import UsageError
from robotmaze.learning import dataset
from robotmaze.learning.dataset import Dataset
from robotmaze.world.maze import TUTOR_WALLS
from robotmaze.world.modes import ModeSchedule, StretchSpec, check_cued_sequence, parse_modes

STEPS = 5000  # About 13 loops: several stretches of 1 to 3 loops.
SPEC = "alternate:1-3,cued:1-3"


@pytest.fixture(scope="module")
def mixed():
    """A short mixed dataset and its rollout (about 3 s)."""
    return dataset.generate(steps=STEPS, seed=4, modes=SPEC, progress=False)


def test_specs_are_parsed_and_bad_ones_refused():
    assert parse_modes(" Alternate:2-4, cued:3 ") == (
        StretchSpec("alternate", 2, 4),
        StretchSpec("cued", 3, 3),
    )
    for bad, match in [
        ("", "1 to"),
        ("alternate", "MODE:N"),
        ("sometimes:2", "MODE:N"),
        ("cued:4-2", "LO <= HI"),
        ("cued:0", "LO <= HI"),
        ("cued:2-1001", "1000"),
        ("cued:2,", "MODE:N"),
    ]:
        with pytest.raises(UsageError, match=match):
            parse_modes(bad)


def test_schedules_come_from_the_seed_and_keep_their_stretch_lengths():
    a = ModeSchedule.draw("alternate:2-4,cued:1-3", 7, 200)
    assert a == ModeSchedule.draw("alternate:2-4,cued:1-3", 7, 200)
    assert a.modes != ModeSchedule.draw("alternate:2-4,cued:1-3", 8, 200).modes
    assert len(a.modes) == len(a.letters) == 200
    stretches = a.stretches(200)
    assert [s[0] for s in stretches[:4]] == ["alternate", "cued", "alternate", "cued"]
    for mode, _, loops in stretches[:-1]:  # The last is cut at 200.
        assert (2 <= loops <= 4) if mode == "alternate" else (1 <= loops <= 3)
    assert set(a.letters) == {"L", "R"}
    assert a.to_dict(10)["modes"] == a.modes[:10]


def test_the_mixed_dataset_stores_its_schedule(mixed):
    data, _ = mixed
    meta = data.metadata
    decisions = meta["decisions"]
    assert len(decisions) >= 10
    schedule = ModeSchedule.for_steps(SPEC, 4, STEPS)
    assert meta["modes"] == schedule.to_dict(len(decisions))
    assert meta["modes"]["spec"] == SPEC
    assert len(meta["modes"]["stretches"]) >= 4  # Both modes, switching.
    assert meta["sequence"] == decisions  # The tutor takes every loop requested.


def test_the_tutor_alternates_when_uncued_and_follows_the_cues_when_cued(mixed):
    data, _ = mixed
    modes = data.metadata["modes"]
    decided = data.decisions
    assert decided == data.metadata["decisions"]
    # Every decision is right under the switch-aware score (the first uncued one is unscored).
    result = mode_scoring.score(modes["modes"], modes["letters"], decided)
    assert set(result["marks"]) <= {"1", "-"} and result["marks"].count("-") <= 1
    assert result["cued_accuracy"] == 1.0 and result["uncued_accuracy"] == 1.0
    assert data.metadata["collisions"] == 0


def test_cues_are_lit_only_before_cued_decisions_with_their_letter(mixed):
    data, _ = mixed
    modes = data.metadata["modes"]["modes"]
    shown = np.where(data.cues[:, 0] > 0, "R", np.where(data.cues[:, 1] > 0, "L", ""))
    before = 0
    for k, step in enumerate(data.decision_steps):
        lit = set(shown[before:step]) - {""}
        if modes[k] == "c":
            assert lit == {data.decisions[k]}
        else:
            assert not lit
        before = step


def test_tutor_walls_close_the_branch_not_requested(mixed):
    data, log = mixed
    right_up = TUTOR_WALLS.index("tutor_right_up")
    right_down = TUTOR_WALLS.index("tutor_right_down")
    for k, step in enumerate(data.decision_steps):
        walls = log.tutor_walls[step - 1]
        # The right wall closing the bottom branch asks for L, the top one for R.
        assert walls[right_down] == (data.decisions[k] == "L")
        assert walls[right_up] == (data.decisions[k] == "R")


def test_labels_follow_the_decisions(mixed):
    data, _ = mixed
    first = data.decision_steps[0]
    assert np.all(data.loop[:first] == 0)
    codes = {"L": 1, "R": 2}
    for k, step in enumerate(data.decision_steps):
        assert data.loop[step] == codes[data.decisions[k]]
        if k:
            assert data.next_decision[step - 1] == codes[data.decisions[k]]


def test_the_schedule_survives_a_save(mixed, tmp_path):
    data, _ = mixed
    data.save(tmp_path / "mixed.npz")
    assert Dataset.load(tmp_path / "mixed.npz").metadata["modes"] == data.metadata["modes"]


def test_all_cued_is_the_plain_dataset_of_its_letters():
    """A schedule of cued stretches only drives exactly as the plain sequence of its letters:
    the modal itinerary changes nothing but where the requests come from."""
    steps, seed = 1500, 2
    letters = ModeSchedule.for_steps("cued:5", seed, steps).letters
    modal, _ = dataset.generate(steps=steps, seed=seed, modes="cued:5", progress=False)
    plain, _ = dataset.generate(steps=steps, seed=seed, sequence=letters, progress=False)
    for name in ("ranges", "cues", "target", "pose", "loop", "decision_steps"):
        np.testing.assert_array_equal(getattr(modal, name), getattr(plain, name))


def test_all_uncued_drives_as_the_alternation_without_cues():
    steps = 1500
    seed = next(
        s for s in range(50) if ModeSchedule.for_steps("alternate:5", s, steps).letters[0] == "R"
    )
    modal, _ = dataset.generate(steps=steps, seed=seed, modes="alternate:5", progress=False)
    plain, _ = dataset.generate(steps=steps, seed=seed, sequence="RL", progress=False)
    for name in ("ranges", "target", "pose", "loop", "decision_steps"):
        np.testing.assert_array_equal(getattr(modal, name), getattr(plain, name))
    assert not modal.cues.any() and plain.cues.any()


def test_modes_and_a_sequence_are_exclusive():
    with pytest.raises(UsageError, match="not both"):
        dataset.generate(steps=10, sequence="RRL", modes="cued:2", progress=False)


def test_generate_cli_writes_a_mixed_dataset(tmp_path):
    out = tmp_path / "mixed.npz"
    run = subprocess.run(
        [sys.executable, "-m", "robotmaze", "generate", "--steps", "1200", "--seed", "1",
         "--modes", "cued:1,alternate:1", "--out", str(out), "--quiet"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "modes cued:1,alternate:1" in run.stdout
    assert Dataset.load(out).metadata["modes"]["modes"].startswith("ca")
    bad = subprocess.run(
        [sys.executable, "-m", "robotmaze", "generate", "--modes", "often:2", "--out", str(out)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert bad.returncode == 2 and "often:2" in bad.stderr and "Traceback" not in bad.stderr


def test_the_default_cued_letters_are_the_random_stream_unchanged():
    """Without a sequence the letters are those the letter stream always gave, for every
    decision, and naming "random" changes nothing."""
    for spec, seed, stream in [("alternate:2-4,cued:2-4", 0, 0), ("cued:2-4,alternate:2-4", 3, 1)]:
        default = ModeSchedule.draw(spec, seed, 60, stream=stream)
        drawn = np.random.default_rng(np.random.SeedSequence([seed, stream, 32]))
        expected = "".join("L" if b else "R" for b in drawn.integers(0, 2, size=60))
        assert default.letters == expected
        assert ModeSchedule.draw(spec, seed, 60, stream=stream, sequence="random") == default
        assert "sequence" not in default.to_dict(60)


def test_a_named_sequence_is_read_by_the_cued_decisions_in_order():
    default = ModeSchedule.draw("alternate:1-3,cued:1-3", 5, 80)
    aabb = ModeSchedule.draw("alternate:1-3,cued:1-3", 5, 80, sequence="aabb")
    assert aabb.modes == default.modes and aabb.sequence == "LLRR"
    cued = [k for k, m in enumerate(aabb.modes) if m == "c"]
    # The sequence continues across cued stretches; uncued decisions keep their letters.
    assert "".join(aabb.letters[k] for k in cued) == ("LLRR" * 80)[: len(cued)]
    for k, m in enumerate(aabb.modes):
        if m == "a":
            assert aabb.letters[k] == default.letters[k]
    assert aabb.to_dict(10)["sequence"] == "LLRR"
    assert ModeSchedule.draw("cued:4", 5, 8, sequence="ABAB").letters == "LRLRLRLR"


def test_runs_are_random_runs_of_three_to_four_equal_letters():
    schedule = ModeSchedule.draw("cued:5,alternate:2", 9, 400, sequence="runs")
    cued = "".join(c for c, m in zip(schedule.letters, schedule.modes, strict=True) if m == "c")
    lengths = [len(m.group()) for m in re.finditer(r"L+|R+", cued)]
    assert len(lengths) > 20
    assert set(lengths[:-1]) == {3, 4}  # The last run is cut at the schedule's end.
    other = ModeSchedule.draw("cued:5,alternate:2", 10, 400, sequence="runs")
    assert other.letters != schedule.letters  # Drawn from the seed.


def test_bad_cued_sequences_are_refused():
    assert check_cued_sequence(" Random ") == "random" and check_cued_sequence("RUNS") == "runs"
    for bad in ("", "ABC", "often"):
        with pytest.raises(UsageError, match="random or runs"):
            check_cued_sequence(bad)
    with pytest.raises(UsageError, match="random or runs"):
        ModeSchedule.draw("cued:2", 0, 4, sequence="LXR")
