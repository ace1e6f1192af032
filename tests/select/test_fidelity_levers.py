"""Levers unit_detrend and round_weight, and the window guide's fallback on a small corpus (issue 25)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import FAP_IDS, replace
from avdb.select.lockstep import build_selector
from avdb.select.methods import AVDB, PAPER
from avdb.select.selector import round_peaks
from avdb.select.trajectory import TrajectoryGuide, WindowGuide, expected_bank, slow_share, take_drift
from avdb.synthesis.synthesizer import synth_file


def selector(store, cfg):
    with store.connect() as conn:
        return build_selector(conn, cfg)


@pytest.fixture
def take(demo_corpus):
    return demo_corpus / "t002_r1.wav", demo_corpus / "t002_r1.TextGrid"


def two_takes(rng, n=600, dt=0.01):
    """Two takes 100 s apart on one axis: a fast signal plus a take's own constant offset."""
    t = np.r_[np.arange(n) * dt, 100.0 + np.arange(n) * dt]
    fast = rng.normal(0, 1, (2 * n, 15))
    offset = np.r_[np.full(n, 20.0), np.full(n, -30.0)][:, None] * np.ones(15)
    return t, fast, offset


def test_take_drift_finds_each_takes_own_offset_and_nothing_when_off():
    rng = np.random.default_rng(0)
    t, fast, offset = two_takes(rng)
    expected = np.zeros_like(fast)
    bank = fast + offset
    bank[:, 7] = np.nan                                       # a FAP not captured
    d = take_drift(t, bank, expected, window_s=0.5)
    ok = np.arange(15) != 7
    np.testing.assert_allclose(d[:, ok], offset[:, ok], atol=1.5)   # the offset, not the other take's
    assert (d[:, 7] == 0).all()
    assert (take_drift(t, bank, expected, window_s=0.0) == 0).all()
    # what the phones explain (``expected``) is not drift
    np.testing.assert_allclose(take_drift(t, bank, np.nan_to_num(bank), window_s=0.5), 0.0, atol=1e-9)


def test_slow_share_tells_a_posture_from_phone_motion():
    rng = np.random.default_rng(1)
    t, fast, offset = two_takes(rng)
    bank = fast.copy()
    bank[:, :5] += offset[:, :5]                              # FAPs 0–4 drift, the rest only move fast
    d = take_drift(t, bank, np.zeros_like(bank), window_s=0.5)
    share = slow_share(bank, np.zeros_like(bank), d)
    assert (share[:5] > 0.9).all() and (share[5:] < 0.1).all()


def test_unit_detrend_moves_only_the_slow_faps_and_off_is_the_old_output(built_store, take):
    store, _ = built_store
    on = replace(PAPER, method="avdb", unit_detrend=0.5)
    sel = selector(store, on)
    u = sel.units
    expected = expected_bank(TrajectoryGuide.fit(sel), sel)
    share = slow_share(u.bank, expected, take_drift(u.bank_t, u.bank, expected, window_s=0.5))
    moved = ~np.isclose(sel.unit_bank, u.bank, equal_nan=True).all(axis=0)
    np.testing.assert_array_equal(moved, share >= on.detrend_share)   # exactly the FAPs whose residual is slow
    assert moved.any()                                   # the demo talker's corners and jaw drift
    a, b = synth_file(store, *take, cfg=on), synth_file(store, *take, cfg=PAPER)
    assert not np.array_equal(a.selection.frames, b.selection.frames)
    off = synth_file(store, *take, cfg=replace(on, unit_detrend=0.0, method="paper"))
    np.testing.assert_array_equal(off.selection.frames, b.selection.frames)


def test_round_peaks_are_the_peak_narrowing_and_protrusion_over_the_knots():
    c53, c54, c16, c17 = (FAP_IDS.index(f) for f in (53, 54, 16, 17))
    k = np.zeros((2, 3, 15))
    k[0, 1, [c53, c54]] = -10.0                   # the corners 10 FAPU together at mid phone
    k[0, 2, [c53, c54]] = 4.0                     # and spread at ¾
    k[0, 0, [c16, c17]] = 6.0                     # the lips 6 forward at ¼
    k[1, :, c53] = np.nan                         # not captured: read as 0
    k[1, :, c16], k[1, :, c17] = -2.0, -4.0       # pulled back throughout
    np.testing.assert_allclose(round_peaks(k.reshape(2, -1)), [[10.0, 6.0], [0.0, -3.0]])


def test_round_weight_picks_rounder_units_and_off_is_the_old_output(built_store, take):
    store, _ = built_store
    base = replace(PAPER, method="avdb", guide_weight=10.0)
    strong = replace(base, round_weight=100.0)
    a, b = synth_file(store, *take, cfg=strong), synth_file(store, *take, cfg=base)
    sel = selector(store, strong)
    batch = sel.stack([a.targets])
    q = np.arange(len(batch.phone))
    short_a = sel.round_shortfall(batch, q, a.selection.rows)
    short_b = sel.round_shortfall(batch, q, b.selection.rows)
    assert short_b.sum() > 0                              # the take has a unit rounding less than its guide
    assert short_a.sum() < short_b.sum()
    assert (short_a[~np.isin(a.targets.phone.astype(str), ("uw", "ow", "w"))] == 0).all()
    off = synth_file(store, *take, cfg=replace(strong, round_weight=0.0))
    np.testing.assert_array_equal(off.selection.frames, b.selection.frames)


def test_the_window_guide_needs_enough_units_per_phone(built_store):
    store, _ = built_store
    sel = selector(store, replace(AVDB, guide_window=1.0, window_min_units=1e9))
    assert isinstance(sel.guide, TrajectoryGuide)               # too few units: the 3-knot means
    sel = selector(store, replace(AVDB, guide_window=1.0, window_min_units=1.0))
    assert isinstance(sel.guide, WindowGuide)
