"""The trained ESN's file: one .npz archive of plain arrays and a JSON metadata string.

Entries (no pickle, so a file cannot run code when loaded):

- `W_data`, `W_indices`, `W_indptr`, `W_shape`: the recurrent weights W as CSR parts;
- `Win` (units, n_inputs), `bias` (units,): input weights and reservoir bias;
- `Wout` (features, n_outputs), `readout_bias` (n_outputs,): the readout (features = units,
  plus n_inputs with `input_to_readout`);
- `state` (units,): the reservoir state, where a closed loop continues;
- `metadata`: JSON with `format` ("robotmaze.esn") and `format_version` (1), the config,
  seed, n_inputs, units, the ReservoirPy and robotmaze versions, the noise generator's state
  (so a loaded model draws the noise the saved one would have) and the caller's `extra`.

`read` checks every entry's presence, shape, dtype and finiteness, so a foreign, truncated
or edited file fails with one line naming what is wrong, never deep inside NumPy later.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import reservoirpy
from scipy import sparse

from robotmaze import __version__ as PACKAGE_VERSION  # noqa: N812 (set before any import)
from robotmaze.errors import UsageError, first_line
from robotmaze.files import atomic_path
from robotmaze.reservoir.config import EsnConfig
from robotmaze.reservoir.readout import Readout

MODEL_FORMAT = "robotmaze.esn"  # `format` entry of a saved model's metadata.
MODEL_FORMAT_VERSION = 1
MODEL_KEYS = (  # In the order they are written (the same bytes for the same network).
    "W_data",
    "W_indices",
    "W_indptr",
    "W_shape",
    "Win",
    "bias",
    "Wout",
    "readout_bias",
    "state",
    "metadata",
)
_ZIP_MAGIC = b"PK\x03\x04"  # First bytes of every non-empty .npz file.


@dataclasses.dataclass(frozen=True)
class ModelContents:
    """Everything a model file holds about a network, as `Esn` builds and rebuilds it.

    Attributes:
      config, seed: the network's hyperparameters and seed.
      W: (units, units) CSR; Win: (units, n_inputs); bias: (units,).
      readout: the trained readout.
      state: (units,) reservoir state.
      noise_rng_state: the noise generator's `bit_generator.state` (a PCG64 dict).
    """

    config: EsnConfig
    seed: int
    W: sparse.csr_array
    Win: np.ndarray
    bias: np.ndarray
    readout: Readout
    state: np.ndarray
    noise_rng_state: dict[str, Any]


def write(path: str | Path, contents: ModelContents, extra: Mapping[str, Any] | None) -> None:
    """Writes `contents` and `extra` (JSON-serialisable facts) to `path`, atomically.

    Raises:
      TypeError: if `extra` is not JSON-serialisable.
    """
    config = contents.config
    metadata = {
        "format": MODEL_FORMAT,
        "format_version": MODEL_FORMAT_VERSION,
        "config": config.to_dict(),
        "seed": contents.seed,
        "n_inputs": config.n_inputs,
        "units": config.units,
        "reservoirpy_version": reservoirpy.__version__,
        "robotmaze_version": PACKAGE_VERSION,
        "noise_rng_state": contents.noise_rng_state,
        "extra": dict(extra or {}),
    }
    w = contents.W
    arrays = {
        "W_data": w.data,
        "W_indices": w.indices,
        "W_indptr": w.indptr,
        "W_shape": np.array(w.shape, dtype=np.int64),
        "Win": contents.Win,
        "bias": contents.bias,
        "Wout": contents.readout.weights,
        "readout_bias": contents.readout.bias.copy(),
        "state": contents.state,
        "metadata": np.array(json.dumps(metadata)),
    }
    with atomic_path(path, ".npz") as tmp, open(tmp, "wb") as file:
        np.savez(file, **arrays)


def read(path: str | Path) -> tuple[ModelContents, dict[str, Any]]:
    """The contents and the metadata (see the module docstring) of a file `write` wrote.

    Raises:
      UsageError: (one line) if the file is missing, not an .npz archive, truncated, or
        lacks or misshapes any entry (a foreign file).
    """
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"{path}: no such ESN model file")
    with open(path, "rb") as file:
        if file.read(len(_ZIP_MAGIC)) != _ZIP_MAGIC:
            raise UsageError(f"{path}: not an ESN model file (not an .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            keys = set(archive.files)
            if keys != set(MODEL_KEYS):
                missing = sorted(set(MODEL_KEYS) - keys) or ["none"]
                unknown = sorted(keys - set(MODEL_KEYS)) or ["none"]
                raise UsageError(
                    f"{path}: not an ESN model file (missing: {', '.join(missing)}; "
                    f"unknown: {', '.join(unknown)})"
                )
            arrays = {key: archive[key] for key in MODEL_KEYS}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error) as error:
        if isinstance(error, UsageError):
            raise
        raise UsageError(f"{path}: unreadable ESN model file ({first_line(error)})") from error
    return _contents(arrays, str(path))


def _contents(arrays: dict[str, np.ndarray], source: str) -> tuple[ModelContents, dict[str, Any]]:
    meta = _parse_metadata(arrays["metadata"], source)
    config = EsnConfig.from_dict(meta["config"], source=f"{source}: config")
    if meta.get("units") != config.units or meta.get("n_inputs") != config.n_inputs:
        raise UsageError(f"{source}: metadata units/n_inputs disagree with its config")
    n, m, k = config.units, config.n_inputs, config.n_outputs
    features = n + (m if config.input_to_readout else 0)
    shapes = {
        "Win": (n, m),
        "bias": (n,),
        "Wout": (features, k),
        "readout_bias": (k,),
        "state": (n,),
    }
    for key, shape in shapes.items():
        _check_array(arrays[key], key, shape, "f", source)
    noise_state = meta.get("noise_rng_state")
    try:  # Checked now, so a bad state fails here and not at the first noisy step.
        np.random.Generator(np.random.PCG64()).bit_generator.state = noise_state
    except (TypeError, ValueError) as error:
        raise UsageError(f"{source}: bad noise generator state ({first_line(error)})") from error
    contents = ModelContents(
        config=config,
        seed=check_seed(meta.get("seed"), source),
        W=_csr_from_parts(arrays, n, source),
        Win=arrays["Win"],
        bias=arrays["bias"],
        readout=Readout(weights=arrays["Wout"], bias=arrays["readout_bias"]),
        state=arrays["state"],
        noise_rng_state=noise_state,
    )
    return contents, meta


def check_seed(seed: Any, source: str = "ESN") -> int:
    """`seed` as an int if it is a non-negative integer, else UsageError."""
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool) and seed >= 0:
        return int(seed)
    raise UsageError(f"{source}: seed must be a non-negative integer, got {seed!r}")


def _parse_metadata(entry: np.ndarray, source: str) -> dict[str, Any]:
    if entry.ndim != 0 or entry.dtype.kind != "U":
        raise UsageError(f"{source}: not an ESN model file (metadata is not a string)")
    try:
        meta = json.loads(str(entry))
    except ValueError as error:
        raise UsageError(f"{source}: metadata is not JSON ({first_line(error)})") from error
    if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
        raise UsageError(f"{source}: not an ESN model file (metadata format is not {MODEL_FORMAT})")
    if meta.get("format_version") != MODEL_FORMAT_VERSION:
        raise UsageError(
            f"{source}: ESN model format version {meta.get('format_version')!r}, "
            f"this robotmaze reads {MODEL_FORMAT_VERSION}"
        )
    if not isinstance(meta.get("config"), dict):
        raise UsageError(f"{source}: metadata has no config")
    return meta


def _check_array(
    array: np.ndarray, key: str, shape: tuple[int, ...], kind: str, source: str
) -> None:
    """Raises UsageError unless `array` has this shape and dtype kind ("f" float64, "i")."""
    if array.shape != shape:
        raise UsageError(f"{source}: {key} has shape {array.shape}, expected {shape}")
    if kind == "f" and (array.dtype != np.float64 or not np.all(np.isfinite(array))):
        raise UsageError(f"{source}: {key} must be finite float64, got {array.dtype}")
    if kind == "i" and array.dtype.kind not in "iu":
        raise UsageError(f"{source}: {key} must be integers, got {array.dtype}")


def _csr_from_parts(arrays: dict[str, np.ndarray], units: int, source: str) -> sparse.csr_array:
    """W rebuilt from its saved CSR parts, after checking they form a valid (units, units)."""
    data, indices, indptr = arrays["W_data"], arrays["W_indices"], arrays["W_indptr"]
    _check_array(arrays["W_shape"], "W_shape", (2,), "i", source)
    if tuple(int(v) for v in arrays["W_shape"]) != (units, units):
        raise UsageError(f"{source}: W_shape is {arrays['W_shape'].tolist()}, expected {units}^2")
    nnz = data.shape[0] if data.ndim == 1 else -1
    _check_array(data, "W_data", (nnz,), "f", source)
    _check_array(indices, "W_indices", (nnz,), "i", source)
    _check_array(indptr, "W_indptr", (units + 1,), "i", source)
    if (
        indptr[0] != 0
        or indptr[-1] != nnz
        or np.any(np.diff(indptr) < 0)
        or (nnz and (indices.min() < 0 or indices.max() >= units))
    ):
        raise UsageError(f"{source}: W's CSR parts are inconsistent")
    return sparse.csr_array((data, indices, indptr), shape=(units, units))
