"""The series an ESN is given, checked where they enter: inputs and the tutor's headings.

Both are (T, ...) float64 arrays, one row per control step; a wrong shape, a non-numeric
value, NaN, infinity or a value beyond `MAX_MAGNITUDE` fails here with a one-line
`UsageError`, before any reservoir runs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robotmaze.errors import UsageError, first_line

# The robot's inputs are metres and 0/1 cues, its headings radians. The ridge regression sums
# products of them over every step: at 1e200 these overflow to inf (SciPy then raises deep in
# its solver), and far below that the fit has lost all precision.
MAX_MAGNITUDE = 1e6


def _check_magnitude(values: np.ndarray, what: str) -> None:
    largest = float(np.max(np.abs(values)))
    if largest > MAX_MAGNITUDE:
        raise UsageError(
            f"ESN {what} must lie within +-{MAX_MAGNITUDE:g}, got a value of magnitude "
            f"{largest:.3g}: rescale them"
        )


def check_inputs(inputs: Any, n_inputs: int) -> np.ndarray:
    """`inputs` as a finite float64 (T, n_inputs) array with T >= 1, every value within
    +-`MAX_MAGNITUDE`, else UsageError."""
    try:
        x = np.asarray(inputs, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise UsageError(f"ESN inputs are not a numeric array ({first_line(error)})") from error
    if x.ndim != 2 or x.shape[1] != n_inputs or x.shape[0] == 0:
        raise UsageError(f"ESN inputs must have shape (T, {n_inputs}) with T >= 1, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise UsageError("ESN inputs contain NaN or infinite values")
    _check_magnitude(x, "inputs")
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
    _check_magnitude(y, "targets")
    return y[:, 0]
