"""The echo state network that learns to imitate the tutor, built on ReservoirPy 0.4 nodes.

The network is the paper's: a leaky reservoir of tanh units driven by the inputs (8 sensors,
then 2 cues in experiment 2) and a linear readout with a bias, trained by ridge regression to
output the tutor's heading. One time step is one control step. The reservoir update is

    x[t+1] = (1 - lr) x[t] + lr tanh(W x[t] + Win u[t+1] + b) + noise xi[t+1],  xi ~ N(0, I)

and the output is y[t] = Wout . [u[t]; x[t]] + c: the paper's readout sees the inputs as well
as the reservoir ("X is the concatenation of 1, the input and the neurons activation
vectors"; `input_to_readout = true`, the default), or only x[t] (`input_to_readout = false`).

ReservoirPy 0.4 differs from the 0.3 the authors used, and this module says which it follows:

- Noise: 0.4 has no `noise_rc`. `NoisyReservoir` adds it back exactly where 0.3 put it (after
  the leaky integration, not scaled by lr: 0.3's `forward_internal`), or optionally inside the
  activation (`noise_placement = "pre_activation"`). The choice matters: after the leak the
  noise is not multiplied by lr, so at lr = 0.0181 it is about 1/lr = 55 times stronger than
  inside tanh: with the uncued preset the states (std 0.65) jitter by a std of about 0.08,
  against 0.001 inside tanh (measured).
- Bias: 0.4 draws none by default (`bias_scaling = 0`, what we use); 0.3 drew a Bernoulli
  +-1 bias at the input connectivity, which `bias_scaling = 1` reproduces.
- Readout: 0.4's `Ridge(fit_bias=True)` centres states and targets, so its bias is not
  penalised; 0.3 solved the [1; x] design with the bias penalised like every weight. The two
  differ by ridge * c^2 in the loss, negligible here (ridge <= 1e-3 against 7,200 samples).

One integer seed decides everything: a `numpy.random.SeedSequence(seed)` spawns one stream
for ReservoirPy's initialisers (W, Win, bias) and one for the reservoir noise, so the same
seed gives bit-identical matrices, states and readout weights.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import tomllib
import zipfile
import zlib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import reservoirpy
from reservoirpy import mat_gen, observables
from reservoirpy.nodes import Reservoir, Ridge
from reservoirpy.utils.random import rand_generator
from scipy import sparse

from robotmaze.errors import UsageError, first_line
from robotmaze.files import atomic_path
from robotmaze.reservoir import targets

N_SENSORS = 8  # Rangefinder inputs; any further input columns are cues.
NOISE_PLACEMENTS = ("post_leak", "pre_activation")
PRESET_NAMES = ("uncued", "cued", "uncued_code", "uncued_physics", "cued_physics")
MODEL_FORMAT = "robotmaze.esn"  # `format` entry of a saved model's metadata.
MODEL_FORMAT_VERSION = 1
_MODEL_KEYS = (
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
_RUN_CHUNK_STEPS = 4096  # Steps per reservoir run when only outputs are kept (caps memory).


# Configuration.


@dataclasses.dataclass(frozen=True, kw_only=True)
class EsnConfig:
    """Hyperparameters of the ESN (the paper's table plus the reference code's training split).

    Rates and step counts are per control step. Construction validates every field and raises
    `UsageError` naming the field, so a config read from a file fails with a clear message.

    Attributes:
      spectral_radius: spectral radius of W (dimensionless).
      leak_rate: leak rate lr of the units, in (0, 1] [1/step].
      ridge: Tikhonov regularisation of the readout (>= 0).
      units: number of reservoir neurons.
      n_inputs: input columns: 8 sensors, then cues (10 with the 2 cues of experiment 2).
      input_connectivity: density of Win, in (0, 1].
      rc_connectivity: density of W, in (0, 1].
      noise: std of the Gaussian reservoir noise added every step (ReservoirPy 0.3 `noise_rc`).
      noise_placement: "post_leak" (0.3's formula, the noise is added to the new state) or
        "pre_activation" (added to tanh's argument, so scaled by lr and tanh').
      input_scaling: scale of the sensor columns of Win (and of all columns if uncued).
      cue_scaling: scale of the cue columns (inputs 8 and up) of Win; None when uncued.
      bias_scaling: scale of the reservoir bias. 0 is ReservoirPy 0.4's default (no bias);
        ReservoirPy 0.3 drew a Bernoulli +-1 bias on a fraction `input_connectivity` of the
        units, which 1.0 reproduces.
      warmup: steps discarded from the start of training before the readout is fitted.
      train_steps: training block length [steps]; the reference trains on the first block
        and tests on the rest.
      input_to_readout: the readout sees [u; x] (the paper's equation) rather than x alone.
      target: what the readout outputs (`robotmaze.reservoir.targets`): "heading", the unwrapped
        heading (the paper's), or "heading_vector", its (cos, sin), which has no winding.
    """

    spectral_radius: float
    leak_rate: float
    ridge: float
    units: int = 1400
    n_inputs: int = N_SENSORS
    input_connectivity: float = 0.2
    rc_connectivity: float = 0.19
    noise: float = 1e-2
    noise_placement: str = "post_leak"
    input_scaling: float = 1.0
    cue_scaling: float | None = None
    bias_scaling: float = 0.0
    warmup: int = 800
    train_steps: int = 8000
    input_to_readout: bool = True
    target: str = "heading"

    @property
    def n_outputs(self) -> int:
        """Readout outputs: 1 for "heading", 2 for "heading_vector"."""
        return targets.n_outputs(self.target)

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = _typed_value(field.name, getattr(self, field.name), field.type)
            object.__setattr__(self, field.name, value)
        _check_range(self)

    def input_scaling_vector(self) -> np.ndarray:
        """Per-input scale of Win's columns, shape (n_inputs,): sensors, then cues."""
        scale = np.full(self.n_inputs, self.input_scaling)
        if self.cue_scaling is not None:
            scale[N_SENSORS:] = self.cue_scaling
        return scale

    def to_dict(self) -> dict[str, Any]:
        """All fields as a JSON-ready dict (inverse of `from_dict`)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "ESN config") -> EsnConfig:
        """The config with these fields; every field without a default must be present.

        Args:
          data: field name -> value, e.g. `to_dict()`'s output read back from JSON.
          source: where the dict came from, prefixed to error messages.

        Raises:
          UsageError: on an unknown or missing key, or a value of the wrong type or range.
        """
        _check_keys(data, source)
        required = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
        missing = [name for name in required if name not in data]
        if missing:
            raise UsageError(f"{source}: missing ESN config key(s) {', '.join(missing)}")
        try:
            return cls(**data)
        except UsageError as error:
            raise UsageError(f"{source}: {error}") from error


def _typed_value(name: str, value: Any, annotation: str) -> Any:
    """`value` checked against the field's annotation ("int", "float", ...), floats as float."""
    is_number = isinstance(value, int | float) and not isinstance(value, bool)
    if annotation == "int":
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise UsageError(f"ESN config key {name!r} must be an integer, got {value!r}")
    if annotation == "bool":
        if isinstance(value, bool):
            return value
        raise UsageError(f"ESN config key {name!r} must be true or false, got {value!r}")
    if annotation == "str":
        if isinstance(value, str):
            return value
        raise UsageError(f"ESN config key {name!r} must be a string, got {value!r}")
    if value is None and annotation == "float | None":
        return None
    if is_number and math.isfinite(value):
        return float(value)
    raise UsageError(f"ESN config key {name!r} must be a finite number, got {value!r}")


def _check_range(config: EsnConfig) -> None:
    """Raises UsageError for the first field outside its valid range."""
    rules = [
        ("units", config.units >= 1, ">= 1"),
        ("n_inputs", config.n_inputs >= 1, ">= 1"),
        ("input_connectivity", 0 < config.input_connectivity <= 1, "in (0, 1]"),
        ("rc_connectivity", 0 < config.rc_connectivity <= 1, "in (0, 1]"),
        ("noise", config.noise >= 0, ">= 0"),
        ("noise_placement", config.noise_placement in NOISE_PLACEMENTS, f"{NOISE_PLACEMENTS}"),
        ("spectral_radius", config.spectral_radius > 0, "> 0"),
        ("leak_rate", 0 < config.leak_rate <= 1, "in (0, 1]"),
        ("ridge", config.ridge >= 0, ">= 0"),
        ("bias_scaling", config.bias_scaling >= 0, ">= 0"),
        ("warmup", config.warmup >= 0, ">= 0"),
        ("train_steps", config.train_steps > config.warmup, "> warmup"),
        ("target", config.target in targets.TARGETS, f"one of {targets.TARGETS}"),
    ]
    for name, ok, rule in rules:
        if not ok:
            raise UsageError(
                f"ESN config key {name!r} must be {rule}, got {getattr(config, name)!r}"
            )
    if config.cue_scaling is not None and config.n_inputs <= N_SENSORS:
        raise UsageError(
            f"ESN config: cue_scaling needs cue inputs after the {N_SENSORS} sensors, "
            f"but n_inputs is {config.n_inputs}"
        )


def _check_keys(data: Mapping[str, Any], source: str) -> None:
    known = {f.name for f in dataclasses.fields(EsnConfig)}
    for key in data:
        if key not in known:
            raise UsageError(
                f"{source}: unknown ESN config key {key!r} (known: {', '.join(sorted(known))})"
            )


def _read_preset(name: str) -> EsnConfig:
    """The preset shipped as `robotmaze/reservoir/presets/esn_<name>.toml`."""
    text = (
        resources.files("robotmaze")
        .joinpath("reservoir", "presets", f"esn_{name}.toml")
        .read_text()
    )
    return EsnConfig.from_dict(tomllib.loads(text), source=f"preset {name!r}")


#: The paper's two hyperparameter sets, read from robotmaze/presets/esn_*.toml.
PRESETS: dict[str, EsnConfig] = {name: _read_preset(name) for name in PRESET_NAMES}


def load_config(name_or_path: str | Path) -> EsnConfig:
    """A preset by name ("uncued", "cued"), or a TOML file that overrides one.

    The file holds EsnConfig fields (`leak_rate = 0.05`) and optionally `preset = "cued"`,
    the base it overrides ("uncued" if absent). A cued base cannot be turned uncued from
    TOML (TOML has no null): start from "uncued" instead.

    Raises:
      UsageError: on an unknown name or missing file, invalid TOML, an unknown key or a
        value of the wrong type or range (the message names the key).
    """
    if str(name_or_path) in PRESETS:
        return PRESETS[str(name_or_path)]
    path = Path(name_or_path)
    if not path.is_file():
        raise UsageError(
            f"{name_or_path}: neither an ESN preset ({', '.join(PRESETS)}) nor a config file"
        )
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise UsageError(f"{path}: unreadable ESN config ({first_line(error)})") from error
    base_name = data.pop("preset", "uncued")
    if base_name not in PRESETS:
        raise UsageError(
            f"{path}: ESN config key 'preset' must be one of {', '.join(PRESETS)}, "
            f"got {base_name!r}"
        )
    _check_keys(data, str(path))
    try:
        return dataclasses.replace(PRESETS[base_name], **data)
    except UsageError as error:
        raise UsageError(f"{path}: {error}") from error


# The reservoir node.


class NoisyReservoir(Reservoir):
    """ReservoirPy 0.4's `Reservoir` with the reservoir noise of ReservoirPy 0.3 restored.

    ReservoirPy 0.4 removed the `noise_rc` argument; the paper's reservoir used it. With
    `noise_placement="post_leak"` (default) the update is ReservoirPy 0.3's (equation
    "internal", `forward_internal`), noise added after the leaky integration:

        x[t+1] = (1 - lr) x[t] + lr f(W x[t] + Win u + bias) + noise_rc xi,  xi ~ N(0, I);

    with "pre_activation" it is added inside the activation instead:

        x[t+1] = (1 - lr) x[t] + lr f(W x[t] + Win u + bias + noise_rc xi).

    xi is drawn from `noise_rng`, one `standard_normal(units)` per step, so two nodes with
    equal generators and states produce equal states. With `noise_rc == 0` nothing is drawn
    and the update is exactly `Reservoir._step`'s, operation for operation.

    Args:
      units: number of neurons (see `Reservoir`).
      noise_rc: std of the noise [state units per step].
      noise_placement: "post_leak" or "pre_activation".
      noise_seed: seed or `numpy.random.Generator` for the noise.
      **kwargs: any other `Reservoir` argument (lr, sr, W, Win, bias, seed, ...).
    """

    def __init__(
        self,
        units: int | None = None,
        *,
        noise_rc: float = 0.0,
        noise_placement: str = "post_leak",
        noise_seed: int | np.random.Generator | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(units, **kwargs)
        if noise_placement not in NOISE_PLACEMENTS:
            raise ValueError(f"noise_placement must be one of {NOISE_PLACEMENTS}")
        self.noise_rc = float(noise_rc)
        self.noise_placement = noise_placement
        self.noise_rng = rand_generator(noise_seed)

    def _step(self, state: dict[str, np.ndarray], x: np.ndarray) -> dict[str, np.ndarray]:
        s = state["out"]
        pre = self.W @ s + self.Win @ x + self.bias
        if self.noise_rc and self.noise_placement == "pre_activation":
            pre = pre + self.noise_rc * self.noise_rng.standard_normal(self.units)
        next_state = (1 - self.lr) * s + self.lr * self.activation(pre)
        if self.noise_rc and self.noise_placement == "post_leak":
            next_state = next_state + self.noise_rc * self.noise_rng.standard_normal(self.units)
        return {"out": next_state}


# The network.


class Esn:
    """Reservoir (`NoisyReservoir`) plus ridge readout (`reservoirpy.nodes.Ridge`).

    The reservoir's state persists between calls: `fit` starts from zero and leaves the
    state where training ended, `run` (open loop, recorded inputs) and `step` (closed loop,
    one input at a time) continue from the current state. `step` over a sequence gives the
    same states and outputs, bit for bit, as `run` on it (both go through the node's own
    update and the same readout dot product).

    Attributes:
      config: the hyperparameters.
      seed: the seed every random number came from.
      reservoir: the ReservoirPy node (W as a CSR sparse array, Win dense, bias a vector).
      readout: the ReservoirPy `Ridge` node; None before `fit`.
      metadata: the metadata of the file a loaded model came from (see `save`); {} otherwise.
    """

    def __init__(self, config: EsnConfig, seed: int) -> None:
        """Draws the reservoir's matrices (W rescaled to the spectral radius: about 0.3 s
        for 1400 units).

        Raises:
          UsageError: if the seed is not a non-negative integer.
        """
        seed = _check_seed(seed)
        matrix_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
        if config.bias_scaling > 0:
            # 0.3's bias: +-1 on a fraction input_connectivity of the units. Keyword arguments
            # given here take precedence over those Reservoir passes (connectivity=1.0).
            bias = mat_gen.bernoulli(
                connectivity=config.input_connectivity, input_scaling=config.bias_scaling
            )
        else:
            bias = 0.0
        reservoir = NoisyReservoir(
            units=config.units,
            lr=config.leak_rate,
            sr=config.spectral_radius,
            input_scaling=config.input_scaling_vector(),
            input_connectivity=config.input_connectivity,
            rc_connectivity=config.rc_connectivity,
            bias=bias,
            input_dim=config.n_inputs,
            seed=np.random.default_rng(matrix_seq),
            noise_rc=config.noise,
            noise_placement=config.noise_placement,
            noise_seed=np.random.default_rng(noise_seq),
        )
        reservoir.initialize(np.zeros((1, config.n_inputs)))
        reservoir.W = sparse.csr_array(reservoir.W)
        reservoir.Win = _dense(reservoir.Win)  # 8-10 columns: dense is faster than COO.
        reservoir.bias = np.broadcast_to(_dense(reservoir.bias).ravel(), (config.units,)).copy()
        self._setup(config, seed, reservoir, None)

    def _setup(
        self, config: EsnConfig, seed: int, reservoir: NoisyReservoir, readout: Ridge | None
    ) -> None:
        self.config = config
        self.seed = seed
        self.reservoir = reservoir
        self.metadata: dict[str, Any] = {}
        self.readout: Ridge | None = None
        self._w: np.ndarray | None = None  # Wout (features, n_outputs), contiguous.
        self._c = np.zeros(config.n_outputs)  # Readout bias.
        if readout is not None:
            self._set_readout(readout)

    def _set_readout(self, readout: Ridge) -> None:
        self.readout = readout
        self._w = np.ascontiguousarray(readout.Wout, dtype=np.float64)
        self._c = np.asarray(readout.bias, dtype=np.float64).ravel().copy()

    def __repr__(self) -> str:
        return (
            f"Esn(units={self.config.units}, n_inputs={self.config.n_inputs}, "
            f"seed={self.seed}, fitted={self.is_fitted})"
        )

    # Accessors.

    @property
    def is_fitted(self) -> bool:
        """Whether the readout has been trained (or loaded)."""
        return self._w is not None

    @property
    def W(self) -> sparse.csr_array:  # noqa: N802 (the usual name)
        """Recurrent weights, (units, units), CSR. Do not modify."""
        return self.reservoir.W

    @property
    def Win(self) -> np.ndarray:  # noqa: N802
        """Input weights, (units, n_inputs), with the per-input scaling applied."""
        return self.reservoir.Win

    @property
    def bias(self) -> np.ndarray:
        """Reservoir bias, (units,)."""
        return self.reservoir.bias

    @property
    def Wout(self) -> np.ndarray:  # noqa: N802
        """Readout weights, (features, n_outputs).

        Raises:
          RuntimeError: before `fit`.
        """
        return self._fitted_readout().Wout

    @property
    def readout_bias(self) -> np.ndarray:
        """The readout's constant term c, (n_outputs,)."""
        self._fitted_readout()
        return self._c.copy()

    @property
    def state(self) -> np.ndarray:
        """A copy of the current reservoir state, (units,)."""
        return self.reservoir.state["out"].copy()

    def reset(self, state: np.ndarray | None = None) -> None:
        """Sets the reservoir state: zeros, or a copy of `state` (units,).

        The noise generator is left where it is.

        Raises:
          UsageError: if `state` has the wrong shape or is not finite.
        """
        if state is None:
            self.reservoir.reset()
            return
        s = np.array(state, dtype=np.float64)
        if s.shape != (self.config.units,) or not np.all(np.isfinite(s)):
            raise UsageError(
                f"reservoir state must be {self.config.units} finite numbers, got shape {s.shape}"
            )
        self.reservoir.state = {"out": s}

    def checkpoint(self) -> dict[str, Any]:
        """The reservoir state and the noise generator's state, for `restore`."""
        return {"state": self.state, "noise": self._noise_state()}

    def restore(self, checkpoint: Mapping[str, Any]) -> None:
        """Puts the network back where `checkpoint()` was taken: the same states and noise
        follow, so closed loops started from one checkpoint are independent runs."""
        self.reset(checkpoint["state"])
        self._set_noise_state(checkpoint["noise"])

    # Training and running.

    def fit(self, inputs: np.ndarray, headings: np.ndarray) -> Esn:
        """Trains the readout on the first `train_steps` steps, from a zero state.

        Runs the reservoir over inputs[:train_steps] (noise on), discards the first `warmup`
        states and fits the ridge readout with a bias on the rest, to the headings encoded
        as `config.target` says. The reservoir keeps the state reached at the end of
        training, where a closed loop should start.

        Args:
          inputs: (T, n_inputs) array; only the first min(T, train_steps) rows are used.
          headings: (T,) or (T, 1) array, the tutor's (unwrapped) heading for each row [rad].

        Returns:
          self.

        Raises:
          UsageError: on wrong shapes, non-finite values, or no more steps than `warmup`.
        """
        x = _as_inputs(inputs, self.config.n_inputs)
        y = targets.encode(self.config.target, _as_targets(headings, len(x))[:, 0])
        steps = min(len(x), self.config.train_steps)
        if steps <= self.config.warmup:
            raise UsageError(
                f"need more than warmup = {self.config.warmup} training steps, got {steps}"
            )
        self.reservoir.reset()
        states = self.reservoir.run(x[:steps])
        readout = Ridge(ridge=self.config.ridge, fit_bias=True)
        readout.fit(self._features(x[:steps], states), y[:steps], warmup=self.config.warmup)
        self._set_readout(readout)
        return self

    def run(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Runs the network open loop on recorded inputs, from the current state.

        Args:
          inputs: (T, n_inputs) array.

        Returns:
          (headings (T,), states (T, units)); row t is the state after input t, and the
          heading read from the readout there (`targets.decode`: in [-pi, pi] for a
          "heading_vector" target). The state after the last row is kept.

        Raises:
          UsageError: on wrong shapes or non-finite inputs.
          RuntimeError: before `fit`.
        """
        outputs, states = self.run_outputs(inputs)
        return targets.decode(self.config.target, outputs), states

    def run_outputs(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`run`, returning the raw readout outputs (T, n_outputs) instead of headings."""
        w = self._fitted_weights()
        x = _as_inputs(inputs, self.config.n_inputs)
        states = self.reservoir.run(x)
        features = self._features(x, states)
        outputs = np.empty((len(states), self.config.n_outputs))
        for t, f in enumerate(features):  # The same product as `step` (one BLAS call over
            outputs[t] = f @ w  # all rows would differ from it in the last bits).
        return outputs + self._c, states

    def step(self, u: np.ndarray) -> float:
        """One closed-loop step: feeds input `u` (n_inputs,), returns the heading [rad].

        This is the robot controller's hot loop; its cost is essentially that of the sparse
        W @ x product (see `run` for the update). Inputs are not checked for NaN here.

        Raises:
          UsageError: if `u` has the wrong shape.
          RuntimeError: before `fit`.
        """
        w = self._fitted_weights()
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (self.config.n_inputs,):
            raise UsageError(f"ESN input must have shape ({self.config.n_inputs},), got {u.shape}")
        s = self.reservoir.step(u)
        if self.config.input_to_readout:
            s = np.concatenate([u, s.ravel()])
        return float(targets.decode(self.config.target, s.ravel() @ w + self._c))

    def _features(self, inputs: np.ndarray, states: np.ndarray) -> np.ndarray:
        """What the readout sees for each row: [u; x] or x (see `input_to_readout`)."""
        return np.hstack([inputs, states]) if self.config.input_to_readout else states

    def _fitted_readout(self) -> Ridge:
        if self.readout is None:
            raise RuntimeError("the ESN readout is not trained: call fit() or Esn.load() first")
        return self.readout

    def _fitted_weights(self) -> np.ndarray:
        if self._w is None:
            self._fitted_readout()
        return self._w

    def _predict(self, inputs: np.ndarray) -> np.ndarray:
        """`run_outputs(inputs)[0]` without keeping every state (in chunks; same numbers)."""
        outputs = np.empty((len(inputs), self.config.n_outputs))
        for start in range(0, len(inputs), _RUN_CHUNK_STEPS):
            stop = start + _RUN_CHUNK_STEPS
            outputs[start:stop] = self.run_outputs(inputs[start:stop])[0]
        return outputs

    def _noise_state(self) -> dict[str, Any]:
        return self.reservoir.noise_rng.bit_generator.state

    def _set_noise_state(self, state: dict[str, Any]) -> None:
        self.reservoir.noise_rng.bit_generator.state = state

    # Files.

    def save(self, path: str | Path, extra: Mapping[str, Any] | None = None) -> None:
        """Writes the trained network to one .npz file, atomically.

        The file holds W as CSR parts (W_data, W_indices, W_indptr, W_shape), Win, bias,
        Wout (features, n_outputs) (features = units, plus n_inputs with
        input_to_readout), readout_bias (n_outputs,), the current state, and `metadata`:
        a JSON string with the format name and version, config, seed, n_inputs, units,
        ReservoirPy and robotmaze versions, the noise generator's state (so a loaded model
        continues with the same noise) and `extra`.

        Args:
          path: the file to write (conventionally *.npz).
          extra: JSON-serialisable facts to keep with the model, e.g. the dataset's sha256.

        Raises:
          RuntimeError: before `fit`.
          TypeError: if `extra` is not JSON-serialisable.
        """
        from robotmaze import __version__ as package_version

        readout = self._fitted_readout()
        metadata = {
            "format": MODEL_FORMAT,
            "format_version": MODEL_FORMAT_VERSION,
            "config": self.config.to_dict(),
            "seed": self.seed,
            "n_inputs": self.config.n_inputs,
            "units": self.config.units,
            "reservoirpy_version": reservoirpy.__version__,
            "robotmaze_version": package_version,
            "noise_rng_state": self._noise_state(),
            "extra": dict(extra or {}),
        }
        w = self.W
        arrays = {
            "W_data": w.data,
            "W_indices": w.indices,
            "W_indptr": w.indptr,
            "W_shape": np.array(w.shape, dtype=np.int64),
            "Win": self.Win,
            "bias": self.bias,
            "Wout": np.asarray(readout.Wout, dtype=np.float64),
            "readout_bias": self._c.copy(),
            "state": self.state,
            "metadata": np.array(json.dumps(metadata)),
        }
        with atomic_path(path, ".npz") as tmp, open(tmp, "wb") as file:
            np.savez(file, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Esn:
        """Reads a network written by `save`; it continues exactly as the saved one would.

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
                if keys != set(_MODEL_KEYS):
                    missing = sorted(set(_MODEL_KEYS) - keys) or ["none"]
                    unknown = sorted(keys - set(_MODEL_KEYS)) or ["none"]
                    raise UsageError(
                        f"{path}: not an ESN model file (missing: {', '.join(missing)}; "
                        f"unknown: {', '.join(unknown)})"
                    )
                arrays = {key: archive[key] for key in _MODEL_KEYS}
        except (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error) as error:
            if isinstance(error, UsageError):
                raise
            raise UsageError(f"{path}: unreadable ESN model file ({first_line(error)})") from error
        return cls._from_arrays(arrays, str(path))

    @classmethod
    def _from_arrays(cls, arrays: dict[str, np.ndarray], source: str) -> Esn:
        meta = _parse_metadata(arrays["metadata"], source)
        config = EsnConfig.from_dict(meta["config"], source=f"{source}: config")
        seed = meta.get("seed")
        if meta.get("units") != config.units or meta.get("n_inputs") != config.n_inputs:
            raise UsageError(f"{source}: metadata units/n_inputs disagree with its config")
        n, m = config.units, config.n_inputs
        w = _csr_from_parts(arrays, n, source)
        features = n + (m if config.input_to_readout else 0)
        k = config.n_outputs
        dense_shapes = {"Win": (n, m), "bias": (n,), "Wout": (features, k), "readout_bias": (k,)}
        dense_shapes["state"] = (n,)
        for key, shape in dense_shapes.items():
            _check_array(arrays[key], key, shape, "f", source)
        noise_rng = np.random.Generator(np.random.PCG64())
        try:
            noise_rng.bit_generator.state = meta["noise_rng_state"]
        except (KeyError, TypeError, ValueError) as error:
            raise UsageError(
                f"{source}: bad noise generator state ({first_line(error)})"
            ) from error
        reservoir = NoisyReservoir(
            units=n,
            lr=config.leak_rate,
            W=w,
            Win=arrays["Win"],
            bias=arrays["bias"],
            input_dim=m,
            seed=0,  # Unused: every matrix is given.
            noise_rc=config.noise,
            noise_placement=config.noise_placement,
            noise_seed=noise_rng,
        )
        reservoir.initialize(np.zeros((1, m)))
        reservoir.state = {"out": arrays["state"].copy()}
        readout = Ridge(
            ridge=config.ridge, fit_bias=True, Wout=arrays["Wout"], bias=arrays["readout_bias"]
        )
        readout.initialize(np.zeros((1, features)))
        esn = cls.__new__(cls)
        esn._setup(config, _check_seed(seed, source), reservoir, readout)
        esn.metadata = meta
        return esn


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


def _check_seed(seed: Any, source: str = "ESN") -> int:
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool) and seed >= 0:
        return int(seed)
    raise UsageError(f"{source}: seed must be a non-negative integer, got {seed!r}")


def _dense(matrix: Any) -> np.ndarray:
    array = matrix.toarray() if sparse.issparse(matrix) else np.asarray(matrix)
    return np.ascontiguousarray(array, dtype=np.float64)


def _as_inputs(inputs: Any, n_inputs: int) -> np.ndarray:
    """`inputs` as a finite float64 (T, n_inputs) array with T >= 1, else UsageError."""
    try:
        x = np.asarray(inputs, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise UsageError(f"ESN inputs are not a numeric array ({first_line(error)})") from error
    if x.ndim != 2 or x.shape[1] != n_inputs or x.shape[0] == 0:
        raise UsageError(f"ESN inputs must have shape (T, {n_inputs}) with T >= 1, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise UsageError("ESN inputs contain NaN or infinite values")
    return x


def _as_targets(values: Any, steps: int) -> np.ndarray:
    """`values` (targets) as a finite float64 (steps, 1) array, else UsageError."""
    try:
        y = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise UsageError(f"ESN targets are not a numeric array ({first_line(error)})") from error
    if y.ndim == 1:
        y = y[:, None]
    if y.shape != (steps, 1):
        raise UsageError(f"ESN targets must have shape ({steps},) or ({steps}, 1), got {y.shape}")
    if not np.all(np.isfinite(y)):
        raise UsageError("ESN targets contain NaN or infinite values")
    return y


# Evaluation.


def metrics(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, float]:
    """Errors of a prediction, computed with `reservoirpy.observables`.

    Args:
      y_true, y_pred: (T,) series, or (T, k) for k outputs; with k > 1 every measure is
        computed per column and averaged (as for the two outputs of a "heading_vector").

    Returns:
      nrmse: RMSE / (max - min of y_true): `observables.nrmse(norm="minmax")`, ReservoirPy's
        default and the reference code's convention (the paper's numbers).
      nrmse_std: RMSE / std(y_true) (population std), the paper's formula:
        `observables.nrmse(norm_value=std)`. (Its norm="var" divides by the variance.)
      r2: 1 - SSE / SST, `observables.rsquare`.
      rmse: `observables.rmse`.
      A constant y_true gives inf or nan for the normalised ones.

    Raises:
      UsageError: unless both have the same shape, (T,) or (T, k), with T >= 2.
    """
    t, p = (np.asarray(a, dtype=np.float64) for a in (y_true, y_pred))
    t, p = (a[:, None] if a.ndim == 1 else a for a in (t, p))
    if t.ndim != 2 or t.shape != p.shape or len(t) < 2:
        raise UsageError(
            f"metrics need two (T,) or (T, k) series, T >= 2; got {t.shape} and {p.shape}"
        )
    columns = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for a, b in zip(t.T, p.T, strict=True):
            columns.append(
                {
                    "nrmse": float(observables.nrmse(a, b, norm="minmax")),
                    "nrmse_std": float(observables.nrmse(a, b, norm_value=float(np.std(a)))),
                    "r2": float(observables.rsquare(a, b)),
                    "rmse": float(observables.rmse(a, b)),
                }
            )
    return {key: float(np.mean([c[key] for c in columns])) for key in columns[0]}


def heading_error_rad(heading: np.ndarray, predicted: np.ndarray) -> float:
    """RMS of the heading error wrapped to [-pi, pi] [rad]: comparable across targets."""
    error = np.angle(np.exp(1j * (np.asarray(predicted) - np.asarray(heading))))
    return float(np.sqrt(np.mean(error**2)))


def train_and_evaluate(
    inputs: np.ndarray, headings: np.ndarray, config: EsnConfig, seed: int
) -> tuple[Esn, dict[str, Any]]:
    """Builds an ESN, fits it on the first `train_steps` steps, tests it open loop on the rest.

    The test run continues from the state where training ended, as in the reference code.
    Afterwards the returned network is put back at the end of training (its state and its
    noise generator), so a closed loop started from it begins where training ended and
    draws the same noise it would have without the test run; the state the test run ended
    in is returned separately.

    Args:
      inputs: (T, n_inputs), T > train_steps.
      headings: (T,) or (T, 1), the tutor's unwrapped heading [rad].
      config: hyperparameters.
      seed: decides every matrix and the noise.

    Returns:
      (esn, result) where result holds: "metrics" (see `metrics`, on the test block, of the
      readout's outputs against their targets: the heading itself, or its (cos, sin) for a
      "heading_vector" target; plus "heading_rmse_rad", the wrapped heading error),
      "predictions" (T - train_steps,) headings, "state_after_test" (units,),
      "train_steps", "test_steps", "seed", and "timings" in seconds: "build_seconds"
      (drawing the matrices), "fit_seconds" (reservoir run over the training block plus
      ridge solve), "run_seconds" (the open-loop test run).

    Raises:
      UsageError: on wrong shapes, or no test steps.
    """
    x = _as_inputs(inputs, config.n_inputs)
    y = _as_targets(headings, len(x))[:, 0]
    if len(x) <= config.train_steps:
        raise UsageError(
            f"need more than train_steps = {config.train_steps} steps to test, got {len(x)}"
        )
    start = time.perf_counter()
    esn = Esn(config, seed)
    built = time.perf_counter()
    esn.fit(x, y)
    fitted = time.perf_counter()
    end_of_training = esn.checkpoint()
    outputs = esn._predict(x[config.train_steps :])
    ran = time.perf_counter()
    state_after_test = esn.state
    esn.restore(end_of_training)
    test = y[config.train_steps :]
    predictions = targets.decode(config.target, outputs)
    result = {
        "metrics": {
            **metrics(targets.encode(config.target, test), outputs),
            "heading_rmse_rad": heading_error_rad(test, predictions),
        },
        "predictions": predictions,
        "state_after_test": state_after_test,
        "train_steps": config.train_steps,
        "test_steps": len(x) - config.train_steps,
        "seed": esn.seed,
        "timings": {
            "build_seconds": built - start,
            "fit_seconds": fitted - built,
            "run_seconds": ran - fitted,
        },
    }
    return esn, result
