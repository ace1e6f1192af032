"""Cepstral mean and variance normalisation of acoustic vectors across speakers (lever
``mfcc_normalise``, DESIGN.md §13).

The spectral part of Eq. 3 compares the input's MFCC thirds with the training units'. Across
speakers the two differ by the vocal tract and the channel, not only by the phone. Each group's
vectors (one speaker's units, or one input utterance) are mapped onto the reference distribution
(all training units): v' = (v − μ_g) / σ_g · σ_ref + μ_ref, with μ, σ per dimension over the
group's speech phones. A group of few phones is shrunk towards the reference
(w = n / (n + k)), so a one-word input is not stretched on two phones' statistics.
"""

from __future__ import annotations

import numpy as np

SHRINK_PHONES = 10.0   # k: a group of k speech phones gets half its own statistics, half the reference's


def group_stats(vectors: np.ndarray, speech: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """(mean, std, n) per dimension over the rows flagged ``speech`` (all rows if none is)."""
    v = vectors[speech] if speech.any() else vectors
    v = np.asarray(v, dtype=np.float64)
    return v.mean(axis=0), v.std(axis=0), len(v)


def cmvn_map(vectors: np.ndarray, groups: np.ndarray, speech: np.ndarray, *, ref_mean: np.ndarray,
             ref_std: np.ndarray, shrink: float = SHRINK_PHONES, floor: float = 1e-6) -> np.ndarray:
    """``vectors`` [n, d] mapped group by group onto the reference mean / std (see module doc).

    groups : [n] integer group of each row (a speaker, or an utterance);
    speech : [n] bool, the rows whose statistics count (silences left out)."""
    out = np.empty(vectors.shape, dtype=np.float64)
    ref_mean, ref_std = np.asarray(ref_mean, np.float64), np.maximum(np.asarray(ref_std, np.float64), floor)
    for g in np.unique(groups):
        m = groups == g
        mu, sd, n = group_stats(vectors[m], speech[m])
        w = n / (n + shrink)
        mu = w * mu + (1 - w) * ref_mean
        sd = np.sqrt(w * sd ** 2 + (1 - w) * ref_std ** 2)
        out[m] = (vectors[m] - mu) / np.maximum(sd, floor) * ref_std + ref_mean
    return out
