"""Boundary refinement at a finer hop (issue 30): a boundary moves to the steepest spectral
change near it, never further than half a frame step, and the word tier follows."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.align import refine
from avdb.align.refine import change_curve, move_edges, refine_boundaries
from avdb.corpus.labels import Interval

FINE = 0.0025        # the refinement hop of a 10 ms aligner


def test_the_change_curve_peaks_at_a_step():
    x = np.r_[np.zeros((40, 3)), np.ones((30, 3))] + np.random.default_rng(1).normal(0, 0.05, (70, 3))
    d = change_curve(x, 6)
    assert int(np.argmax(d)) == 40 and d[0] == -np.inf and d[-1] == -np.inf


@pytest.fixture
def step_at(monkeypatch):
    """Cepstra of 1 s of audio (fine frames, edge j at j · 2.5 ms) that change at the given time."""
    def make(t_s: float):
        j = int(round(t_s / FINE))
        c = np.zeros((400, 4))
        c[j:] = 1.0
        c += np.random.default_rng(j).normal(0, 0.02, c.shape)
        monkeypatch.setattr(refine, "fine_cepstra", lambda samples, hop_s, top_db: c)
    return make


@pytest.mark.parametrize("hmm_s", [0.495, 0.505, 0.5])
def test_a_boundary_moves_to_the_change_within_half_a_frame(step_at, hmm_s):
    step_at(0.5025)
    phones = [Interval(0.0, hmm_s, "aa"), Interval(hmm_s, 1.0, "s")]
    out, moved = refine_boundaries(phones, np.zeros(16000, np.float32), hop_s=0.01, top_db=40.0)
    assert out[0].end_s == out[1].start_s and moved == {hmm_s: out[0].end_s}
    assert (out[0].start_s, out[1].end_s) == (0.0, 1.0) and [iv.label for iv in out] == ["aa", "s"]
    if abs(hmm_s - 0.5025) <= 0.005:
        assert out[0].end_s == pytest.approx(0.5025)                # the change, on the fine grid
    else:
        assert out[0].end_s == pytest.approx(hmm_s + 0.005)          # as far towards it as allowed


def test_a_boundary_far_from_any_change_moves_at_most_half_a_frame(step_at):
    step_at(0.8)
    phones = [Interval(0.0, 0.2, "sil"), Interval(0.2, 0.455, "aa"), Interval(0.455, 1.0, "s")]
    out, _ = refine_boundaries(phones, np.zeros(16000, np.float32), hop_s=0.01, top_db=40.0)
    assert all(abs(a.end_s - b.end_s) <= 0.005 + 1e-9 for a, b in zip(out, phones))


def test_no_interval_is_squeezed_away(step_at):
    step_at(0.2)                                                     # inside a 5 ms phone's neighbour
    phones = [Interval(0.0, 0.2025, "sil"), Interval(0.2025, 0.2075, "t"), Interval(0.2075, 1.0, "aa")]
    out, _ = refine_boundaries(phones, np.zeros(16000, np.float32), hop_s=0.01, top_db=40.0)
    assert all(iv.end_s - iv.start_s >= FINE - 1e-9 for iv in out)


def test_words_follow_their_phones(step_at):
    step_at(0.5025)
    phones = [Interval(0.0, 0.2, "sil"), Interval(0.2, 0.505, "aa"), Interval(0.505, 1.0, "s")]
    words = [Interval(0.0, 0.2, ""), Interval(0.2, 0.505, "ah"), Interval(0.505, 1.0, "s")]
    out, moved = refine_boundaries(phones, np.zeros(16000, np.float32), hop_s=0.01, top_db=40.0)
    assert [(w.start_s, w.end_s) for w in move_edges(words, moved)] == [(iv.start_s, iv.end_s) for iv in out]
