"""Boundary refinement at a finer hop: each phone boundary the HMM placed moves to the steepest
spectral change within half a frame step of it (issue 30).

The HMMs see 10 ms frames, so a boundary they place is known to ±5 ms, and where they put it inside
a transition is whatever maximised their likelihood (a consonant's last state may take the first
frames of the vowel after it). Labellers, and the demo talker's generator, put a boundary where
the spectrum changes fastest. So, at a hop of a quarter frame step (2.5 ms), the change at t is

    D(t) = ‖ mean(c[t − w, t)) − mean(c[t, t + w)) ‖²

over CMS cepstra c1…c16 standardised per take, w = 1.5 frame steps (half the shortest phone a
3-state HMM allows, so both windows stay inside one phone); each boundary moves to the D-maximum
within half a frame step (it never leaves the frame interval the HMM chose). Every constant is the
HMM's frame step times a fixed factor. Measured (boundaries within 20 ms of the generator's): demo
90.9 → 93.4 %, a second talker (seed 1, 25 % faster) 97.3 → 97.7 %; wider searches (± 10, 15 ms)
helped the demo more and hurt the second talker.
"""

from __future__ import annotations

import numpy as np

from avdb.corpus.labels import Interval

FINE = 4            # refinement hop = frame step / FINE
WINDOW = 1.5        # change window each side, in frame steps
REACH = 0.5         # largest move, in frame steps


def change_curve(cepstra: np.ndarray, window: int) -> np.ndarray:
    """D [T + 1]: D[j] is the change at the edge before frame j (between frames j − 1 and j) of
    ``cepstra`` [T, C] (standardised), each side averaged over ``window`` frames (fewer at the
    edges of the take)."""
    T = len(cepstra)
    cs = np.vstack([np.zeros((1, cepstra.shape[1])), np.cumsum(cepstra, axis=0, dtype=np.float64)])
    j = np.arange(T + 1)
    lo, hi = np.maximum(j - window, 0), np.minimum(j + window, T)
    left = (cs[j] - cs[lo]) / np.maximum(j - lo, 1)[:, None]
    right = (cs[hi] - cs[j]) / np.maximum(hi - j, 1)[:, None]
    d = ((left - right) ** 2).sum(axis=1)
    d[(j - lo < 1) | (hi - j < 1)] = -np.inf
    return d


def fine_cepstra(samples, *, hop_s: float, top_db: float, rate: int = 16000) -> np.ndarray:
    """CMS cepstra c1…c16 [T, 16] (log-mel floored ``top_db`` below the loudest band, as the
    self-labelling features are), standardised, of frames centred at (k + ½) · ``hop_s``: the edge
    between frames j − 1 and j is at j · ``hop_s``, so the edges of a coarser grid whose frames are
    centred at multiples of its step are on this one."""
    from avdb.config import MfccConfig
    from avdb.featurize.mfcc import take_mfcc

    half = int(round(hop_s * rate / 2))
    _, c = take_mfcc(np.asarray(samples)[half:], cfg=MfccConfig(hop_s=hop_s), top_db=top_db)
    return (c - c.mean(0)) / (c.std(0) + 1e-6)


def refine_boundaries(phones: list[Interval], samples, *, hop_s: float, top_db: float) -> tuple[list[Interval], dict]:
    """``phones`` (tiling the take, boundaries from an HMM at frame step ``hop_s``) with every
    inner boundary moved to the steepest spectral change within ``REACH`` frame steps; and the map
    old boundary time → new, for the word tier."""
    if len(phones) < 2:
        return list(phones), {}
    fine = hop_s / FINE
    d = change_curve(fine_cepstra(samples, hop_s=fine, top_db=top_db), int(round(WINDOW * FINE)))
    reach = int(round(REACH * FINE))
    old = np.array([iv.end_s for iv in phones[:-1]])
    j0 = np.rint(old / fine).astype(int)                          # the edge before fine frame j is at j · fine
    cand = j0[:, None] + np.arange(-reach, reach + 1)[None, :]                    # [B, 2·reach + 1]
    t = cand * fine
    lo = np.array([iv.start_s for iv in phones[:-1]])[:, None]
    hi = np.array([iv.end_s for iv in phones[1:]])[:, None]
    ok = (cand >= 0) & (cand < len(d)) & (t > lo + fine) & (t < hi - fine)
    score = np.where(ok, d[np.clip(cand, 0, len(d) - 1)], -np.inf)
    best = np.argmax(score, axis=1)
    new = np.where(np.isfinite(score.max(axis=1)), t[np.arange(len(old)), best], old)
    new = np.round(new, 5)
    edges = np.r_[phones[0].start_s, new, phones[-1].end_s]
    out = [Interval(float(a), float(b), iv.label) for iv, a, b in zip(phones, edges[:-1], edges[1:])]
    return out, {round(float(a), 5): float(b) for a, b in zip(old, new)}


def move_edges(intervals: list[Interval], moved: dict) -> list[Interval]:
    """``intervals`` (a word tier on the same boundaries) with its edges moved as ``moved`` says."""
    def at(x: float) -> float:
        return moved.get(round(x, 5), x)

    return [Interval(at(iv.start_s), at(iv.end_s), iv.label) for iv in intervals]
