"""How well a readout's outputs match their targets: the paper's error measures.

`metrics` gives the open-loop scores of the results files (NRMSE in both conventions, R2,
RMSE), computed by `reservoirpy.observables` so they are ReservoirPy's own numbers.
`heading_error_rad` compares headings whatever the readout outputs, so networks trained on
different targets (`robotmaze.reservoir.targets`) can be ranked together.
"""

from __future__ import annotations

import numpy as np
from reservoirpy import observables

from robotmaze.errors import UsageError
from robotmaze.world.geometry import wrap_angle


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
    """RMS of the heading error wrapped to [-pi, pi) [rad]: comparable across targets."""
    error = wrap_angle(np.asarray(predicted) - np.asarray(heading))
    return float(np.sqrt(np.mean(error**2)))
