"""Perceptual measures on constructed streams: bilabial closure and lag (frames)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import FAP_IDS
from avdb.evaluate.perceptual import bilabial_closure, closure, lag_frames, perceptual
from tests.evaluate import talkers

C51, C52 = FAP_IDS.index(51), FAP_IDS.index(52)


def talker(seed: int = 0):
    """Bilabials among open vowels and a fricative only: the recorded closures are the lips' only ones."""
    return talkers.talker(seed, phones=("p", "b", "m", "aa", "s", "iy"))


def test_the_lag_scores_are_cc_of_the_shifted_frames_take_by_take_bit_for_bit():
    """The definition, written plainly: for each lag, every take's frames paired L apart, all takes
    pooled, Eq. 5 per FAP (NaNs, a constant FAP and takes shorter than the lag included)."""
    from avdb.evaluate.metrics import cc, nanmean

    rng = np.random.default_rng(5)
    take = np.repeat([7, 3, 9, 4], [40, 3, 25, 60])        # unsorted ids, one take of 3 frames
    rng.shuffle(take)
    rec = rng.normal(0, 30, (len(take), 15))
    syn = rec + rng.normal(0, 20, rec.shape)
    syn[rng.random(syn.shape) < 0.02] = np.nan
    syn[:, 4] = 1.5
    r = lag_frames(syn, rec, take, max_lag=5)
    want = {}
    for L in range(-5, 6):
        s_rows, r_rows = [], []
        for k in np.unique(take):
            i = np.flatnonzero(take == k)
            if len(i) > abs(L) + 1:
                s_rows.extend(i[max(L, 0):len(i) + min(L, 0)])
                r_rows.extend(i[max(-L, 0):len(i) + min(-L, 0)])
        want[L] = nanmean(cc(syn[np.array(s_rows)], rec[np.array(r_rows)]))
    best = max(want, key=lambda L: (want[L], -abs(L)))
    assert (r["lag"], r["cc_at_lag"], r["cc_at_0"]) == (best, want[best], want[0])


def test_a_stream_that_never_closes_gets_no_closure():
    rec, take, t, ph = talker()
    never = rec.copy()
    never[:, C51] = -50.0
    never[:, C52] = -50.0                      # lips always apart
    r = bilabial_closure(never, rec, take, t, ph["take_id"], ph["phone"], ph["start_s"], ph["end_s"])
    assert r["phones"] > 10 and r["share"] == 0.0


def test_the_recording_itself_closes_every_bilabial():
    rec, take, t, ph = talker()
    r = bilabial_closure(rec, rec, take, t, ph["take_id"], ph["phone"], ph["start_s"], ph["end_s"])
    assert r["share"] == 1.0
    half = rec.copy()
    half[:, [C51, C52]] *= 0.7                 # reaches only 70 % of the closure: below the 80 % bar
    r = bilabial_closure(half, rec, take, t, ph["take_id"], ph["phone"], ph["start_s"], ph["end_s"])
    assert r["share"] == 0.0
    assert closure(rec)[0] == pytest.approx(rec[0, C51] + rec[0, C52])


@pytest.mark.parametrize("k", [-4, -1, 0, 2, 5])
def test_a_stream_shifted_by_k_frames_has_lag_k(k):
    rec, take, t, ph = talker(seed=1)
    shifted = np.empty_like(rec)
    for tk in np.unique(take):                  # synthesis late by k frames within each take
        i = np.flatnonzero(take == tk)
        shifted[i] = np.roll(rec[i], k, axis=0)
    r = lag_frames(shifted, rec, take)
    assert r["lag"] == k
    assert r["cc_at_lag"] > 0.99
    assert perceptual(shifted, rec, take, t, ph)["lag_frames"] == k
