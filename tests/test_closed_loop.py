"""The trained ESN drives the robot alone and alternates: experiment 1's closed loop.

This is the study's real test, at the size that works (`uncued_physics`: 50,000 tutor steps,
45,000 for training). Two reservoirs, not one, so that a pass is not luck: both must make
every decision differ from the previous one, never touch a wall and never leave the 8.
About a minute on 2 cores.
"""

import pytest

from robotmaze.experiments import experiment1
from robotmaze.reservoir.config import load_config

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
