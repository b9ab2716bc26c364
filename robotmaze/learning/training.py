"""Training an ESN on a tutor dataset, as `robotmaze train` and the experiment scripts do.

One function joins the pieces: the dataset's inputs (sensors, plus cues for a cued
config) and target (the tutor's unwrapped heading command), `esn.train_and_evaluate`
(fit on the first `train_steps`, open-loop test on the rest), and the facts a closed
loop needs later, kept in the model file: where the closed loop starts (with the
reservoir state carried over) and the data it came from.

An uncued closed loop starts where training ended, as in the reference code. A cued one
starts at the first decision after that: training may end with the robot in the middle of
the stem, its reservoir integrating the cue the *training* sequence lit, and a closed loop
that requested another letter there would contradict a decision already half taken. So
the reservoir runs on open loop (the recorded inputs) from the end of training to the
step the robot enters the next loop, and the closed loop starts there, the next request
still ahead of it.
"""

from __future__ import annotations

import os
from typing import Any

from robotmaze.errors import UsageError
from robotmaze.learning.dataset import Dataset, file_sha256
from robotmaze.reservoir import esn


def train(
    data: Dataset, config: esn.EsnConfig, seed: int, *, data_sha256: str = ""
) -> tuple[esn.Esn, dict[str, Any]]:
    """Fits an ESN on `data` and tests it open loop.

    Returns:
      The ESN (its state where training ended) and the result of
      `esn.train_and_evaluate`, plus "extra": what `save_model` keeps with the model.
    """
    cued = config.n_inputs == 10
    if config.n_inputs not in (8, 10):
        raise UsageError(
            f"an ESN here takes 8 inputs (sensors) or 10 (with cues), not {config.n_inputs}"
        )
    inputs = data.inputs(cues=cued)
    model, result = esn.train_and_evaluate(inputs, data.target, config, seed)
    start = config.train_steps
    if cued:
        after = data.decision_steps[data.decision_steps >= config.train_steps]
        if after.size == 0:
            raise UsageError(
                f"the dataset has no decision after the {config.train_steps} training steps, "
                "so a cued closed loop has nowhere clean to start: use a longer dataset"
            )
        start = int(after[0])
        if start > config.train_steps:
            model.run(inputs[config.train_steps : start])
    result["extra"] = {
        "data_sha256": data_sha256,
        "data_metadata": data.metadata,
        "closed_loop_start": [float(v) for v in data.pose[start]],
        "closed_loop_start_step": start,
        "open_loop": result["metrics"],
        "cued": cued,
    }
    return model, result


def train_file(
    data_path: str | os.PathLike, config_name: str, seed: int
) -> tuple[esn.Esn, dict[str, Any]]:
    """`train` on a dataset file with a named preset or a TOML config."""
    data = Dataset.load(data_path)
    config = esn.load_config(config_name)
    return train(data, config, seed, data_sha256=file_sha256(data_path))
