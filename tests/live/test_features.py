"""Incremental MFCCs (avdb.live.features) against the offline analysis they stream."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.featurize.mfcc import analysis_basis, mfcc, take_mfcc
from avdb.live.features import OnlineMfcc


def speechlike(seconds=1.3, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * 16000)) / 16000
    x = 0.3 * np.sin(2 * np.pi * (120 + 40 * np.sin(3 * t)) * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 4 * t))
    return (x + 0.01 * rng.normal(size=len(t))).astype(np.float32)


@pytest.mark.parametrize("chunk", [1, 160, 333, 1600])
def test_a_stream_read_to_its_end_has_the_offline_frames(chunk):
    x = speechlike()
    m = OnlineMfcc(analysis_basis())
    for a in range(0, len(x), chunk):
        m.accept(x[a:a + chunk])
    m.finish()
    t, ref = take_mfcc(x)
    assert m.n_frames == len(ref)
    np.testing.assert_allclose(m.frame_times(), t)
    np.testing.assert_allclose(m.cms(), ref, atol=2e-4)


def test_frames_are_ready_when_their_window_is_in_and_never_change_after():
    x = speechlike()
    m = OnlineMfcc(analysis_basis())
    m.accept(x[:16000 // 2])                      # 0.5 s: frames whose window ends by then
    n = m.n_frames
    assert n == (len(x[:8000]) + 256 - 512) // 160 + 1
    early = m.coeffs(0, n).copy()
    m.accept(x[8000:])
    m.finish()
    np.testing.assert_allclose(m.coeffs(0, n), early)
    _, raw = mfcc(x)
    np.testing.assert_allclose(m.coeffs(), raw, atol=2e-4)


def test_digital_silence_keeps_the_floor_of_the_loudest_frame_so_far():
    x = np.concatenate([np.zeros(4000, np.float32), speechlike(0.6)])
    m = OnlineMfcc(analysis_basis())
    for a in range(0, len(x), 320):
        m.accept(x[a:a + 320])
    m.finish()
    np.testing.assert_allclose(m.cms(), take_mfcc(x)[1], atol=2e-4)


def test_a_prior_mean_weighs_as_many_frames_as_asked():
    x = speechlike()
    prior = np.full(16, 3.0)
    m = OnlineMfcc(analysis_basis(), prior_mean=prior, prior_frames=50)
    m.accept(x)
    n = m.n_frames
    expected = (m.coeffs().astype(np.float64).sum(0) + 50 * prior) / (n + 50)
    np.testing.assert_allclose(m.mean(), expected, rtol=1e-6)
