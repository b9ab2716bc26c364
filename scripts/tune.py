"""Tune the uncued ESN for closed-loop driving in the physical maze (Optuna TPE).

The paper tuned for open-loop NRMSE (hyperopt; the authors' code: Optuna TPE). In
physics the open-loop error transfers (NRMSE ~0.02 with the paper's table) but the
closed loop does not, so the objective here is closed-loop: how long each trained ESN
drives alone, from where training ended, before its first collision, off-course move or
repeated decision (as a fraction of `--closed-loop-steps`), averaged over `--seeds`
reservoirs; open-loop NRMSE breaks ties. The first trial is the paper's table.

    python scripts/tune.py --trials 60 --out results/tuning.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from robotmaze.cli.arguments import positive_int
from robotmaze.control import rollout
from robotmaze.control.esn_policy import EsnPolicy
from robotmaze.files import write_json
from robotmaze.learning import dataset
from robotmaze.learning.training import train_and_evaluate
from robotmaze.reservoir.config import EsnConfig, load_config
from robotmaze.world.task import CONTROL_TIMESTEP_S, load

NRMSE_WEIGHT = 0.01  # Open-loop NRMSE only breaks ties between equally long closed loops.
# The authors' code's settings (model_RL_no_cues.json), the second trial.
CODE_TRIAL = {
    "units": 1000,
    "spectral_radius": 1.65,
    "leak_rate": 0.04,
    "input_scaling": 1.0,
    "input_connectivity": 0.09,
    "ridge": 4e-3,
    "noise": 1e-6,
    "noise_placement": "pre_activation",
    "bias_scaling": 0.0,
    "input_to_readout": False,
    "train_steps": 8000,
}


def paper_trial(base: EsnConfig) -> dict[str, Any]:
    """The paper's table as a trial, the first one."""
    return {
        "units": 1400,
        "spectral_radius": base.spectral_radius,
        "leak_rate": base.leak_rate,
        "input_scaling": 1.0,
        "input_connectivity": 0.2,
        "ridge": base.ridge,
        "noise": 1e-2,
        "noise_placement": "post_leak",
        "bias_scaling": 0.0,
        "input_to_readout": False,
        "train_steps": 8000,
    }


def suggest_config(trial: Any, base: EsnConfig) -> EsnConfig:
    """The search space: `base` with the trial's hyperparameters."""
    return dataclasses.replace(
        base,
        units=trial.suggest_categorical("units", [1000, 1400]),
        spectral_radius=trial.suggest_float("spectral_radius", 0.3, 2.0),
        leak_rate=trial.suggest_float("leak_rate", 0.005, 0.5, log=True),
        input_scaling=trial.suggest_float("input_scaling", 0.2, 5.0, log=True),
        input_connectivity=trial.suggest_float("input_connectivity", 0.05, 0.5, log=True),
        ridge=trial.suggest_float("ridge", 1e-9, 10.0, log=True),
        noise=trial.suggest_float("noise", 1e-6, 3e-2, log=True),
        noise_placement=trial.suggest_categorical(
            "noise_placement", ["pre_activation", "post_leak"]
        ),
        bias_scaling=trial.suggest_categorical("bias_scaling", [0.0, 1.0]),
        input_to_readout=trial.suggest_categorical("input_to_readout", [False, True]),
        train_steps=trial.suggest_categorical("train_steps", [8000, 20000, 40000]),
    )


def evaluate(data: dataset.Dataset, config: EsnConfig, seeds: int, steps: int) -> dict[str, Any]:
    """Trains `seeds` reservoirs and drives each alone from where training ended."""
    scores, nrmses, runs = [], [], []
    started = time.perf_counter()
    for seed in range(seeds):
        model, result = train_and_evaluate(data.inputs(), data.target, config, seed)
        env = load(time_limit=float("inf"), start=tuple(data.pose[config.train_steps]))
        policy = EsnPolicy(model, env.task.robot, CONTROL_TIMESTEP_S)
        summary = rollout.summarize(env, rollout.run(env, policy, steps, progress=False))
        failure = summary["first_failure_step"]
        scores.append(steps if failure is None else failure)
        nrmses.append(result["metrics"]["nrmse"])
        runs.append(summary["decisions"])
    return {
        "score": float(np.mean(scores)) / steps - NRMSE_WEIGHT * float(np.mean(nrmses)),
        "survived_steps": scores,
        "nrmse": nrmses,
        "decisions": runs,
        "seconds": time.perf_counter() - started,
    }


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, help="tutor dataset (default: generate one)")
    parser.add_argument("--trials", type=positive_int, default=60)
    parser.add_argument("--seeds", type=positive_int, default=2, help="reservoirs per trial")
    parser.add_argument("--closed-loop-steps", type=positive_int, default=3000)
    parser.add_argument("--out", type=Path, default=Path("results/tuning.json"))
    parser.add_argument("--sampler-seed", type=int, default=0)
    return parser


def main() -> int:
    args = _parser().parse_args()
    import optuna  # An optional dependency (the dev extra): imported only to tune.

    data = dataset.Dataset.load(args.data) if args.data else dataset.generate(seed=0)[0]
    base = load_config("uncued")
    history: list[dict] = []

    def objective(trial: optuna.Trial) -> float:
        found = evaluate(data, suggest_config(trial, base), args.seeds, args.closed_loop_steps)
        history.append({"trial": trial.number, "params": trial.params, **found})
        print(json.dumps(history[-1]), flush=True)
        write_json(args.out, {"trials": history, "best": max(history, key=lambda h: h["score"])})
        return found["score"]

    study = optuna.create_study(
        direction="maximize", sampler=optuna.samplers.TPESampler(seed=args.sampler_seed)
    )
    study.enqueue_trial(paper_trial(base))
    study.enqueue_trial(CODE_TRIAL)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study.optimize(objective, n_trials=args.trials)
    print("best", study.best_params, study.best_value)
    return 0


if __name__ == "__main__":
    sys.exit(main())
