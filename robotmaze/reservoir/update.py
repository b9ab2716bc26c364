"""The reservoir update in straight NumPy/SciPy: `NoisyReservoir._step` without the node's cost.

A ReservoirPy node's `step` checks its input, builds dicts and goes through scipy's
`W @ x` dispatch every call: on the 1400-unit presets that was about 20% on top of the
sparse product itself (measured, `scripts/benchmark.py`). `Update` does the same
operations in the same order on the same arrays, so in float64 its states are
`NoisyReservoir`'s bit for bit (tests/test_reservoir_network.py):

    pre  = W x + Win u + bias          (CSR matvec: scipy's own `csr_matvec` kernel)
    pre += noise_rc xi                 (noise_placement "pre_activation")
    x'   = (1 - lr) x + lr tanh(pre)
    x'  += noise_rc xi                 (noise_placement "post_leak")

With `dtype = "float32"` the matrices and the state are float32 copies of the float64 ones
drawn from the seed (the same draws, the noise cast after it is drawn), which roughly halves
the memory the sparse product reads; the readout stays float64 (the states are cast to
float64, exactly, before it sees them). That changes the numbers, so it is a config choice,
not the default (README, Speed).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import sparse
from scipy.sparse import _sparsetools  # The kernel behind csr_array @ vector.

DTYPES = {"float64": np.float64, "float32": np.float32}  # config.DTYPES, as NumPy types.


class Update:
    """x -> x' for one input, on the matrices of a `NoisyReservoir` (see the module docstring).

    Attributes:
      dtype: np.float64 or np.float32, the type of the matrices and of the states made here.
      units: the reservoir's size.
    """

    def __init__(self, reservoir: Any, dtype: str = "float64") -> None:
        """Takes W (CSR), Win, bias, lr, the noise and its generator from `reservoir` (a
        `network.NoisyReservoir`, which imports this module)."""
        self.dtype = DTYPES[dtype]
        w = sparse.csr_array(reservoir.W)
        self.units = w.shape[0]
        self._indptr, self._indices = w.indptr, w.indices
        self._data = np.ascontiguousarray(w.data, dtype=self.dtype)
        self._win = np.ascontiguousarray(reservoir.Win, dtype=self.dtype)
        self._bias = np.asarray(reservoir.bias, dtype=self.dtype)
        self._lr = reservoir.lr
        self._keep = 1 - reservoir.lr
        self._noise_rc = reservoir.noise_rc
        self._pre_activation = reservoir.noise_placement == "pre_activation"
        self._rng = reservoir.noise_rng

    def __call__(self, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state after input `u` (n_inputs,) from `state` (units,), a new array."""
        s = state if state.dtype == self.dtype else state.astype(self.dtype)
        if self.dtype is not np.float64:
            u = u.astype(self.dtype)
        pre = np.zeros(self.units, dtype=self.dtype)
        _sparsetools.csr_matvec(
            self.units, self.units, self._indptr, self._indices, self._data, s, pre
        )
        pre += self._win @ u
        pre += self._bias
        if self._noise_rc and self._pre_activation:
            pre += self._noise()
        np.tanh(pre, out=pre)
        pre *= self._lr
        nxt = self._keep * s
        nxt += pre
        if self._noise_rc and not self._pre_activation:
            nxt += self._noise()
        return nxt

    def run(self, state: np.ndarray, inputs: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        """Writes the states after each row of `inputs` (T, n_inputs) into `out` (T, units)
        (any float dtype, e.g. the columns of a features block; None keeps none); returns
        the last state."""
        for t in range(len(inputs)):
            state = self(state, inputs[t])
            if out is not None:
                out[t] = state
        return state

    def _noise(self) -> np.ndarray:
        xi = self._noise_rc * self._rng.standard_normal(self.units)
        return xi if self.dtype is np.float64 else xi.astype(self.dtype)
