"""The series an ESN is given, checked where they enter: inputs and the tutor's headings.

Both are (T, ...) float64 arrays, one row per control step; a wrong shape, a non-numeric
value, NaN or infinity fails here with a one-line `UsageError`, before any reservoir runs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robotmaze.errors import UsageError, first_line


def check_inputs(inputs: Any, n_inputs: int) -> np.ndarray:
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


def check_headings(values: Any, steps: int) -> np.ndarray:
    """`values` (the tutor's headings, (steps,) or (steps, 1)) as a finite float64
    (steps,) array, else UsageError."""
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
    return y[:, 0]
