"""The trained ESN drives the robot alone and alternates: experiment 1's closed loop.

This is the study's real test, at the size that works (`uncued_physics`: 50,000 tutor steps,
45,000 for training). Two reservoirs, not one, so that a pass is not luck: both must make
every decision differ from the previous one, never touch a wall and never leave the 8.
About a minute on 2 cores.
"""

import dataclasses
import json

import numpy as np
import pytest

from robotmaze.experiments import closed_loop, experiment1
from robotmaze.reservoir.config import load_config
from robotmaze.reservoir.network import Esn
from robotmaze.world.variations import Perturbations

CLOSED_LOOP_STEPS = 2_500  # About 6 decisions.


@pytest.mark.parametrize("seed", [0, 1])
def test_esn_alternates_alone(tutor_data_50k, seed):
    config = load_config("uncued_physics")
    run = experiment1.run_seed(tutor_data_50k, config, seed, CLOSED_LOOP_STEPS)
    summary = run.closed_loop
    assert run.open_loop["r2"] > 0.99
    assert summary["first_failure_step"] is None, summary
    assert len(summary["decisions"]) >= 5, summary["decisions"]
    assert summary["alternation_accuracy"] == 1.0
    assert summary["collisions"] == 0


def test_a_closed_loop_whose_physics_blows_up_is_a_failed_run():
    """Unstable physics (friction 1e300, out of `variations.parse`'s range, built directly)
    ends the closed loop at its first step: a failed run (not alternating, not following),
    never an exception, for `drive` and for `follow`, which experiments 1 and 2, the
    robustness table and the study call."""
    rng = np.random.default_rng(0)
    config = dataclasses.replace(load_config("uncued"), units=20, warmup=5, train_steps=60)
    model = Esn(config, 0).fit(rng.random((80, 8)), rng.random(80))
    blown = Perturbations(friction=1e300)
    summary, log = closed_loop.drive(model, None, 50, perturb=blown)
    assert (summary["first_failure_kind"], summary["first_failure_step"]) == ("unstable", 0)
    assert summary["alternates"] is False and log.steps == summary["steps"] == 1
    followed, _ = closed_loop.follow(model, None, ["RL", "random"], 0, 50, perturb=blown)
    assert [s["follows"] for s in followed.values()] == [False, False]
    json.dumps(followed, allow_nan=False)


def test_an_uncued_esn_drives_the_same_rollout_whatever_is_requested(physics_model_path):
    """`follow` drives an ESN that takes no cues once and scores that rollout against each
    sequence: driving it separately for each request gives the same steps and summaries."""
    model = Esn.load(physics_model_path)
    start = model.metadata["extra"]["closed_loop_start"]
    names, seed, steps = ["RL", "AABB", "random"], 3, 1_200
    checkpoint = model.checkpoint()
    followed, kept = closed_loop.follow(model, start, names, seed, steps, keep=True)
    for name in names:
        model.restore(checkpoint)
        sequence = closed_loop.requested_sequence(name, seed)
        alone, log = closed_loop.drive(model, start, steps, seed=seed, sequence=sequence)
        np.testing.assert_array_equal(kept[f"/{name}"].pose, log.pose)
        np.testing.assert_array_equal(
            kept[f"/{name}"].series["requested"], closed_loop.requested_series(log, sequence)
        )
        assert {k: v for k, v in followed[name].items() if k != "follows"} == alone
    assert len(followed["RL"]["decisions_taken"]) >= 2
    assert followed["RL"]["sequence_accuracy"] != followed["AABB"]["sequence_accuracy"]
