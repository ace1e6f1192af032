"""The O(n) smoothing solve (avdb/select/banded.py): the dense solve's answer, and the same numbers
from its numpy and compiled loops (issue 26)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import FAP_IDS
from avdb.select.banded import smooth_lanes
from avdb.select.trajectory import constrained_smoothing, min_acceleration

C51, C52 = FAP_IDS.index(51), FAP_IDS.index(52)


@pytest.mark.parametrize("n", [5, 6, 7, 40, 321])
def test_the_banded_solve_is_the_dense_one(n):
    """Pinned frames (weight 1e6) and one λ per lane; 321 frames is past the dense path's limit."""
    rng = np.random.default_rng(n)
    y = np.cumsum(rng.normal(0, 20, (n, 15)), axis=0)
    w = np.ones((n, 15))
    w[rng.integers(0, n, 6), rng.integers(0, 15, 6)] = 1e6
    tau = rng.uniform(0.5, 4.0, 15)
    got = smooth_lanes(y, w, tau ** 4)
    want = np.column_stack([min_acceleration(y[:, j:j + 1], tau[j], w[:, j])[:, 0] for j in range(15)])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize("n", [1, 2, 3, 5, 6, 50, 400])
def test_numpy_and_compiled_loops_agree_bit_for_bit(n):
    rng = np.random.default_rng(100 + n)
    y = rng.normal(0, 50, (n, 15))
    w = np.where(rng.random((n, 15)) < 0.05, 1e6, 1.0)
    lam = rng.uniform(0.1, 30.0, 15)
    np.testing.assert_array_equal(smooth_lanes(y, w, lam), smooth_lanes(y, w, lam, compiled=True))


def test_constrained_smoothing_is_the_same_either_way():
    """Pins, a lip-closure cap (the active set iterates), a NaN column and a column left unsmoothed."""
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(0, 5, (300, 15)), axis=0)
    y[:, 9] = np.nan
    tau = np.full(15, 2.0)
    tau[4] = 0.0
    pins = {C51: {40: 400.0, 200: 10.0}, C52: {40: 300.0}, 0: {120: -80.0}}
    cap = np.full(300, float(np.median(y[:, C51] + y[:, C52])))
    a = constrained_smoothing(y, tau, pins, cap)
    b = constrained_smoothing(y, tau, pins, cap, compiled=True)
    np.testing.assert_array_equal(a, b)
    assert np.isnan(a[:, 9]).all() and np.array_equal(a[:, 4], y[:, 4])
    assert (a[:, C51] + a[:, C52] <= cap + 1e-9).all()
    assert a[120, 0] == pytest.approx(-80.0, abs=0.01)
