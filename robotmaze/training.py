"""Training an ESN on a tutor dataset, as `robotmaze train` and the experiment scripts do.

One function joins the pieces: the dataset's inputs (sensors, plus cues for a cued
config) and target (the tutor's unwrapped heading command), `esn.train_and_evaluate`
(fit on the first `train_steps`, open-loop test on the rest), and the facts a closed
loop needs later, kept in the model file: where training ended (the closed loop starts
there, with the reservoir state carried over) and the data it came from.
"""

from __future__ import annotations

import os
from typing import Any

from robotmaze import esn
from robotmaze.dataset import Dataset, file_sha256
from robotmaze.errors import UsageError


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
    model, result = esn.train_and_evaluate(data.inputs(cues=cued), data.target, config, seed)
    meta = data.metadata
    result["extra"] = {
        "data_sha256": data_sha256,
        "data_metadata": meta,
        "closed_loop_start": [float(v) for v in data.pose[config.train_steps]],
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
