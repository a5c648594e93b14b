"""The quality benchmark's summary figures (``benchmarks/quality.py``), on known values."""

from __future__ import annotations

import importlib.util
from pathlib import Path

BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "quality.py"


def _quality():
    spec = importlib.util.spec_from_file_location("quality_benchmark", BENCHMARK)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_90th_percentile_is_a_ratio_some_world_had_at_nearest_rank():
    """The README's "90th percentile" is the sorted ratio at rank floor(0.9 (n - 1)),
    never an interpolation between two worlds: of 66 ratios, the 59th smallest."""
    quality = _quality()
    ratios = [1.0] * 58 + [1.02, 1.05, 1.1, 1.2, 1.3, 1.4, 1.45, 11.1]
    assert len(ratios) == 66
    assert quality._nearest_rank(list(reversed(ratios)), 0.9) == 1.02
    assert quality._nearest_rank([1.3], 0.9) == 1.3
    assert quality._nearest_rank([], 0.9) is None
