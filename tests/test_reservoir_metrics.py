"""The ESN's scores and targets: both NRMSE conventions, the wrapped heading error, the
heading and (cos, sin) encodings."""

from __future__ import annotations

import numpy as np
import pytest

from robotmaze.errors import UsageError
from robotmaze.reservoir import targets
from robotmaze.reservoir.metrics import heading_error_rad, metrics


def test_metrics_use_both_nrmse_conventions():
    y_true = np.array([0.0, 1.0, 2.0, 3.0])
    y_pred = y_true + np.array([0.1, -0.1, 0.1, -0.1])
    result = metrics(y_true, y_pred[:, None])
    assert result["rmse"] == pytest.approx(0.1)
    assert result["nrmse"] == pytest.approx(0.1 / 3.0)  # RMSE / (max - min)
    assert result["nrmse_std"] == pytest.approx(0.1 / np.std(y_true))  # RMSE / sigma
    assert result["r2"] == pytest.approx(1 - 0.04 / 5.0)  # 1 - SSE / SST
    with pytest.raises(UsageError):
        metrics(y_true, y_pred[:3])


def test_targets_encode_and_decode_modulo_whole_turns():
    heading = np.array([0.3, -2.0, 3.0, 7.0])
    for kind in targets.TARGETS:
        encoded = targets.encode(kind, heading, yaw=heading - 0.1)  # The blend needs a yaw.
        assert encoded.shape == (4, targets.n_outputs(kind))
    wrapped = targets.decode("heading_vector", targets.encode("heading_vector", heading))
    assert np.allclose(np.angle(np.exp(1j * (wrapped - heading))), 0.0)
    assert np.array_equal(targets.decode("heading", targets.encode("heading", heading)), heading)


def test_heading_error_is_wrapped_and_matches_the_complex_formula():
    heading = np.array([0.0, 1.0, -3.0, 2.5])
    predicted = heading + np.array([0.1, 2 * np.pi - 0.2, -4 * np.pi + 0.3, 0.05])
    assert heading_error_rad(heading, predicted) == pytest.approx(
        np.sqrt(np.mean(np.array([0.1, -0.2, 0.3, 0.05]) ** 2)), rel=1e-12
    )
    rng = np.random.default_rng(0)
    heading, predicted = rng.uniform(-20, 20, (2, 5000))
    complex_wrap = np.angle(np.exp(1j * (predicted - heading)))  # The formula it replaced.
    old = float(np.sqrt(np.mean(complex_wrap**2)))
    assert heading_error_rad(heading, predicted) == pytest.approx(old, rel=1e-13)
