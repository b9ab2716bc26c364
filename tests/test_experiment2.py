"""Experiment 2: a cued ESN follows requested sequences; the uncued one cannot.

The closed-loop tests use the real sizes (50,000 tutor steps, `cued_physics`), shared
through session fixtures, and the real command line; about 40 s on 2 cores.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robotmaze.errors import UsageError
from robotmaze.experiments import closed_loop
from robotmaze.world import itinerary
from robotmaze.world.trajectory import Event, Trajectory

ROOT = Path(__file__).resolve().parents[1]
STEPS = 2_400  # About 6 decisions.


def _rollout(model: Path, sequence: str, tmp_path: Path, *extra: str) -> dict:
    rrd = tmp_path / f"{sequence}.rrd"
    subprocess.run(
        [sys.executable, "-m", "robotmaze", "rollout", "--controller", "esn", "--model",
         str(model), "--sequence", sequence, "--steps", str(STEPS), "--rrd", str(rrd),
         "--quiet", *extra],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return json.loads(rrd.with_suffix(".json").read_text())


def test_cued_esn_follows_a_sequence_that_is_not_alternation(cued_model_path, tmp_path):
    summary = _rollout(cued_model_path, "AABB", tmp_path)
    assert summary["requested"].startswith("LLRRLL"), summary["requested"]
    assert summary["sequence_accuracy"] == 1.0, summary
    assert len(summary["decisions_taken"]) >= 5
    assert summary["collisions"] == 0 and summary["off_course"] == 0


def test_cued_esn_follows_a_random_sequence_it_never_saw(cued_model_path, tmp_path):
    summary = _rollout(cued_model_path, "random", tmp_path, "--seed", "7")
    requested = summary["requested"]
    training = closed_loop.training_sequence(0)
    assert requested == itinerary.random_sequence(7)[: len(requested)]
    assert requested not in training * 2  # Not a stretch of the training loop sequence.
    assert summary["sequence_accuracy"] == 1.0, summary


def test_uncued_esn_keeps_alternating_when_asked_for_aabb(physics_model_path, tmp_path):
    summary = _rollout(physics_model_path, "AABB", tmp_path)
    assert summary["alternation_accuracy"] == 1.0, summary
    assert summary["sequence_accuracy"] <= 0.6, summary


def test_cue_band_is_lit_in_the_recording_while_a_cue_is_on(cued_model_path, tmp_path):
    import rerun.chunk as rrc

    summary = _rollout(cued_model_path, "ABAB", tmp_path)
    reader = rrc.RrdReader(tmp_path / "ABAB.rrd")
    chunks = reader.stream().filter(content="/maze/cue", is_static=False).to_chunks()
    steps = np.concatenate([c.to_record_batch().column("step").to_numpy() for c in chunks])
    # The band switches on and off about twice per loop (on at the stem band, off after).
    assert len(summary["decisions_taken"]) <= len(steps) // 2 <= 3 * len(summary["decisions"])


@pytest.mark.parametrize("bad", ["ABC", "", "L R"])
def test_invalid_sequences_are_refused_with_one_line(bad):
    with pytest.raises(UsageError, match="use the letters L/R"):
        closed_loop.check_sequences([bad])
    script = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "experiment2.py"), "--sequences", bad],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert script.returncode == 2
    assert script.stderr.count("\n") == 1 and "use the letters L/R" in script.stderr
    cli = subprocess.run(
        [sys.executable, "-m", "robotmaze", "rollout", "--sequence", bad, "--steps", "10"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert cli.returncode == 2 and cli.stderr.count("\n") == 1


def test_random_sequences_come_from_the_seed_and_mix_repeats_and_alternations():
    a, b = itinerary.random_sequence(3), itinerary.random_sequence(3)
    assert a == b and a != itinerary.random_sequence(4)
    assert set(a) == {"L", "R"} and "LL" in a and "RR" in a and "LR" in a
    assert closed_loop.requested_sequence("random", 3) != closed_loop.training_sequence(3)
    assert closed_loop.requested_sequence("AABB", 3) == "LLRR"


def test_requested_series_switches_after_each_decision():
    log = Trajectory.empty(10)
    log.events = [Event(2, "decision", "L"), Event(6, "decision", "L")]
    series = closed_loop.requested_series(log, "LLR")
    assert np.array_equal(series, [1, 1, 1, 1, 1, 1, 1, -1, -1, -1])


def test_sequence_accuracy_counts_matching_decisions():
    assert itinerary.sequence_accuracy("LLRR", "LRRR") == 0.75
    assert itinerary.sequence_accuracy("", "") is None


def test_judged_in_loops_each_esn_drives_the_budget_of_its_own_datas_pace(tmp_path):
    """With `loops` the cued ESN's closed loops last the budget at the pace of the cued
    dataset, the control's at the pace of its own, and each summary carries its verdict."""
    from conftest import SMALL_CUED_ESN_TOML, SMALL_ESN_TOML

    from robotmaze.control import loop_time
    from robotmaze.experiments import experiment2
    from robotmaze.learning import dataset
    from robotmaze.reservoir.config import load_config

    (tmp_path / "cued.toml").write_text(SMALL_CUED_ESN_TOML)
    (tmp_path / "uncued.toml").write_text(SMALL_ESN_TOML)
    sequence = closed_loop.training_sequence(2)
    cued_data, _ = dataset.generate(steps=3600, seed=2, sequence=sequence, progress=False)
    uncued_data, _ = dataset.generate(steps=3600, seed=2, progress=False)
    run = experiment2.run_seed(
        cued_data, uncued_data, 0, 7000, sequences=("AABB",), control_sequences=("AABB",),
        cued_config=load_config(tmp_path / "cued.toml"),
        uncued_config=load_config(tmp_path / "uncued.toml"), loops=1,
    )  # fmt: skip
    for summary, data in ((run.cued["AABB"], cued_data), (run.uncued["AABB"], uncued_data)):
        assert summary["steps"] == loop_time.loop_time(data.decision_steps).budget(1) < 7000
        assert summary["loop_verdict"]["loops_asked"] == 1
        # Followed: its first decision took the requested loop, with no failure before.
        first = summary["decisions_taken"][:1] == summary["requested"][:1]
        assert not summary["follows"] or first
    results = experiment2.measured(
        [run], load_config(tmp_path / "cued.toml"), cued_data, uncued_data, {}
    )
    assert results["loops"] == 1
    assert "judged in their first 1 decisions" in experiment2.markdown(results)
