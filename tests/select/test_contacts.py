"""Levers contact_keep and lip_floor (issue 25): the smoothing solve keeps the chosen units' lip
contacts and never lets the lips pass through each other."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import FAP_IDS, replace
from avdb.select.lockstep import build_selector
from avdb.select.methods import AVDB
from avdb.select.trajectory import constrained_smoothing, min_acceleration
from avdb.synthesis.synthesizer import synth_file

C51, C52 = FAP_IDS.index(51), FAP_IDS.index(52)


@pytest.fixture
def take(demo_corpus):
    return demo_corpus / "t002_r1.wav", demo_corpus / "t002_r1.TextGrid"


def test_the_constrained_solve_meets_its_pins_and_its_bound():
    rng = np.random.default_rng(0)
    y = np.cumsum(rng.normal(0, 5, (200, 15)), axis=0)
    tau = np.full(15, 2.0)
    np.testing.assert_allclose(constrained_smoothing(y, tau, {}), min_acceleration(y, 2.0), atol=1e-9)
    pins = {C51: {50: 400.0}, C52: {50: 300.0}, 0: {120: -80.0}}
    cap = np.full(200, 500.0)
    x = constrained_smoothing(y, tau, pins, cap)
    assert x[120, 0] == pytest.approx(-80.0, abs=0.01)
    assert x[50, C51] + x[50, C52] == pytest.approx(500.0, abs=0.01)     # the pin held at the bound
    assert (x[:, C51] + x[:, C52] <= cap + 1e-9).all()
    plain = min_acceleration(y, 2.0)
    far = np.abs(np.arange(200) - 50) > 40
    np.testing.assert_allclose(x[far][:, 3], plain[far][:, 3], atol=1e-6)   # other FAPs untouched


def closures(frames, targets, times, phones=("p", "b", "m")):
    c = frames[:, C51] + frames[:, C52]
    out = []
    for p, a, b in zip(targets.phone, targets.start_s, targets.end_s):
        if str(p) in phones:
            i = np.flatnonzero((times >= a) & (times < b))
            i = i if len(i) else [int(np.argmin(np.abs(times - 0.5 * (a + b))))]
            out.append(float(np.max(c[i])))
    return np.array(out)


def test_bilabials_reach_the_closure_of_their_units(built_store, take):
    """Blend and smoothing shave closures off; contact_keep gives each /p b m/ its unit's peak back."""
    store, _ = built_store
    keep = replace(AVDB, contact_keep=1.0)
    raw = replace(keep, contact_keep=0.0, guide_blend=0.0, trajectory_smooth=0.0)   # same choice, unit motion
    k, r, off = (synth_file(store, *take, cfg=c) for c in (keep, raw, replace(keep, contact_keep=0.0)))
    np.testing.assert_array_equal(k.selection.rows, r.selection.rows)
    times = np.arange(len(k.selection.frames)) / keep.fps
    ck, cr, co = (closures(x.selection.frames, k.targets, times) for x in (k, r, off))
    assert len(ck) >= 2
    assert (ck >= cr - 0.5).all()                 # every kept closure as deep as the unit's (FAPU)
    assert (co < cr - 0.5).any()                  # without the lever some were shaved off


def test_the_lips_never_close_past_the_speakers_closed_level(built_store, take):
    store, _ = built_store
    for margin in (0.05, -0.3):                   # -0.3: a bound that binds on this take
        cfg = replace(AVDB, lip_floor=1.0, contact_keep=1.0, lip_floor_margin=margin)
        r = synth_file(store, *take, cfg=cfg)
        with store.connect() as conn:
            cap = build_selector(conn, cfg).lip_level[r.selection.rows]
        times = np.arange(len(r.selection.frames)) / cfg.fps
        of = np.clip(np.searchsorted(r.targets.start_s, times + cfg.lead_ms / 1000, side="right") - 1, 0, None)
        c = r.selection.frames[:, C51] + r.selection.frames[:, C52]
        assert np.isfinite(cap).all() and (c <= cap[of] + 1e-6).all()
    free = synth_file(store, *take, cfg=replace(cfg, lip_floor=0.0))
    assert ((free.selection.frames[:, C51] + free.selection.frames[:, C52]) > cap[of] + 1).any()


def dense_min_acceleration(y, tau, w):
    """The definition, solved densely: argmin Σ w (x − y)² + τ⁴ ‖D²x‖² per column."""
    n = len(y)
    D = np.diff(np.eye(n), 2, axis=0)
    return np.column_stack([np.linalg.solve(np.diag(w[:, j]) + tau ** 4 * D.T @ D, w[:, j] * y[:, j])
                            for j in range(y.shape[1])])


@pytest.mark.parametrize("n", [3, 4, 5, 17, 400])
def test_min_acceleration_solves_its_definition(n):
    rng = np.random.default_rng(n)
    y = np.cumsum(rng.normal(0, 5, (n, 4)), axis=0)
    w = np.where(rng.random((n, 4)) < 0.1, 1e6, 1.0)           # a few frames pinned, per column
    np.testing.assert_allclose(min_acceleration(y, 2.5, w), dense_min_acceleration(y, 2.5, w), rtol=1e-7, atol=1e-7)
    ones = np.ones((n, 4))
    np.testing.assert_allclose(min_acceleration(y, 2.5), dense_min_acceleration(y, 2.5, ones), rtol=1e-9, atol=1e-9)
    y[:, 1] = np.nan                                               # an uncaptured FAP stays NaN
    out = min_acceleration(y, 2.5, w)
    assert np.isnan(out[:, 1]).all() and np.isfinite(out[:, [0, 2, 3]]).all()


@pytest.mark.parametrize("shared", [True, False])
def test_the_compiled_and_numpy_banded_solves_agree_bit_for_bit(shared):
    """A cold one-file synth solves in numpy, a batch compiled: the same numbers either way."""
    from avdb.select.kernels import _kernels, penta_solve_numpy

    rng = np.random.default_rng(1)
    n, m = 257, 6
    lam = 2.7 ** 4
    w = np.ones((n, 1)) if shared else np.where(rng.random((n, m)) < 0.1, 1e6, 1.0)
    d0 = np.ascontiguousarray(np.broadcast_to(w + lam * 6.0, (n, w.shape[1])))
    d1 = np.full((n, w.shape[1]), -4.0 * lam)
    d2 = np.full((n, w.shape[1]), lam)
    b = np.ascontiguousarray(rng.normal(size=(n, m)) * 50)
    compiled = _kernels()[3](d0, d1, d2, b)
    assert np.array_equal(compiled, penta_solve_numpy(d0, d1, d2, b))
