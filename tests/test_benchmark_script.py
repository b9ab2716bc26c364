"""`scripts/benchmark.py`'s memory row measures the command's peak, not the benchmark's."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
BIG_MB = 400  # What the benchmark process holds when the memory row runs (the fit's states).


def _script():
    spec = importlib.util.spec_from_file_location("benchmark", ROOT / "scripts" / "benchmark.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


benchmark = _script()


def test_a_large_parent_does_not_raise_the_childs_peak():
    held = np.ones(BIG_MB * 1_000_000 // 8)  # Touched pages: resident in this process.
    small = benchmark.peak_rss_mb([sys.executable, "-c", "pass"])
    grown = benchmark.peak_rss_mb(
        [sys.executable, "-c", "import numpy as np; a = np.ones(200_000_000 // 8)"]
    )
    assert held.sum() > 0
    assert small < BIG_MB / 4
    assert 200 < grown < 200 + BIG_MB / 2


def test_a_failing_command_is_an_error_with_its_message():
    command = [sys.executable, "-c", "import sys; sys.exit('no robot here')"]
    with pytest.raises(RuntimeError, match="no robot here"):
        benchmark.peak_rss_mb(command)
