"""The per-tick fast paths (issue 17) answer exactly what the numpy calls they replace would.

`make same` proves it on the shipped scenarios; these cover the edge cases a scenario rarely reaches
(NaN, infinities, overflow, values on a bound, signed zeros).
"""

from __future__ import annotations

import numpy as np
import pytest

from igps_cli.control import clip_symmetric
from igps_cli.runner import all_finite

EDGES = [0.0, -0.0, 1e-300, -1e-300, 1.0, -1.0, 1e308, -1e308, np.inf, -np.inf, np.nan]


def _vectors(rng: np.random.Generator, n: int = 3000) -> list[np.ndarray]:
    out = []
    for _ in range(n):
        v = rng.standard_normal(6) * 10.0 ** rng.integers(-5, 6)
        for j in rng.choice(6, size=rng.integers(0, 3), replace=False):
            v[j] = EDGES[rng.integers(len(EDGES))]
        out.append(v)
    return out


def test_all_finite_is_isfinite_all() -> None:
    """Also when finite terms overflow the sum (1e308 + 1e308) or infinities cancel to NaN."""
    rng = np.random.default_rng(7)
    vs = _vectors(rng)
    for a, b in zip(vs[::2], vs[1::2], strict=True):
        assert all_finite(a, b) == bool(np.isfinite(a).all() and np.isfinite(b).all()), (a, b)
    big = np.full(6, 1e308)
    assert all_finite(big, big)  # the sum overflows; every element is finite
    assert not all_finite(np.array([np.inf, -np.inf, 0, 0, 0, 0]))  # the sum is NaN


@pytest.mark.parametrize("limit", [0.05, 0.02, 1e-6 / 125, 1.0])
def test_clip_symmetric_is_np_clip_bit_for_bit(limit: float) -> None:
    rng = np.random.default_rng(11)
    for v in _vectors(rng, 1000):
        v = np.concatenate([v, [limit, -limit, np.nextafter(limit, 1), np.nextafter(-limit, -1)]])
        got, want = clip_symmetric(v, limit), np.clip(v, -limit, limit)
        assert got.tobytes() == want.tobytes(), (v, got, want)
