"""The numbers the parsers show, here so that building them imports no simulation.

Each is the same as the constant of the module that uses it (a test checks every pair):
reading it from there would import MuJoCo and dm_control with `robotmaze --help`.
"""

from __future__ import annotations

from pathlib import Path

MAX_STEPS = 1_000_000  # control.rollout.MAX_STEPS: a run's length at most (14 h simulated).
DATASET_STEPS = 50_000  # learning.dataset.DEFAULT_STEPS: `generate --steps`.
DATASET_HEADING_NOISE_RAD = 0.1  # learning.dataset.DEFAULT_HEADING_NOISE_RAD [rad].
ANALYSIS_STEPS = 7_200  # analysis.collect.DEFAULT_STEPS: `analyse --steps`.
DEFAULT_UNCUED_PRESET = "uncued_blend"  # reservoir.config.DEFAULT_UNCUED_PRESET: `train`.
PAPER_UNCUED_PRESET = "uncued_physics"  # reservoir.config.PAPER_UNCUED_PRESET: the paper's.
TRAINING_METHODS = ("plain", "dagger")  # reservoir.config.TRAINING_METHODS: `train --method`.
LESION_DOSES = (0.10,)  # analysis.memory.DEFAULT_LESION_DOSES: `analyse --lesion-doses`.
LESION_RUNS = 1  # analysis.memory.DEFAULT_LESION_RUNS: `analyse --lesion-runs`.
LESION_STEPS = 800  # analysis.lesions.LESION_STEPS: `analyse --lesion-steps`.
TRANSPLANT_RUNS = 1  # analysis.memory.DEFAULT_TRANSPLANT_RUNS: `analyse --transplant-runs`.
LOOPS = 18  # control.loop_time.DEFAULT_LOOPS: the loops `--loops` is shown with.
# control.loop_time.MAX_CLOSED_LOOP_STEPS: `--max-closed-loop-steps`.
MAX_CLOSED_LOOP_STEPS = 30_000
# experiments.study.REFERENCE_REPORT: the committed study report `study --compare-with` shows.
STUDY_REFERENCE = Path(__file__).resolve().parents[2] / "results" / "study.json"
