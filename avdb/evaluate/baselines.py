"""Baselines a user would otherwise pick, trained on the training split (DESIGN.md §6).

- ``phone_mean``: each phone's mean FAP trajectory (10 knots), warped onto the target phones and
  joined — the phoneme → lip-shape approach.
- ``frame_knn``: the k nearest training frames by a ±2-frame MFCC window (scipy cKDTree).
- ``ridge_context``: ridge regression from a ±5-frame MFCC window to FAPs ("Picture My Voice").
Pure functions on arrays: fit(...) returns a model, predict(...) a [n_frames, 15] stream.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

KNOTS = 10


def _nanmean(x: np.ndarray, axis: int) -> np.ndarray:
    """``np.nanmean`` where a FAP that is never captured is simply NaN (no warning)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=axis)


def context_features(mfcc_t: np.ndarray, mfcc: np.ndarray, at: np.ndarray, *, context: int,
                     hop_s: float = 0.01) -> np.ndarray:
    """Stacked MFCCs at times ``at + k·hop`` for k ∈ −context…context. → [n, (2c+1)·16]."""
    cols = []
    for k in range(-context, context + 1):
        tk = at + k * hop_s
        cols.append(np.column_stack([np.interp(tk, mfcc_t, mfcc[:, j]) for j in range(mfcc.shape[1])]))
    return np.hstack(cols)


@dataclass(frozen=True)
class PhoneMean:
    phones: dict[str, np.ndarray]      # phone → [KNOTS, 15]
    classes: dict[str, np.ndarray]
    overall: np.ndarray                # [KNOTS, 15]


def fit_phone_mean(phone: np.ndarray, phone_class: np.ndarray, trajectories: np.ndarray) -> PhoneMean:
    """trajectories : [n_units, KNOTS, 15] each training unit's FAPs at KNOTS evenly spaced times."""
    def means(keys):
        out = {}
        for k in np.unique(keys):
            out[str(k)] = _nanmean(trajectories[keys == k], axis=0)
        return out
    return PhoneMean(means(phone), means(phone_class), _nanmean(trajectories, axis=0))


def knot_times(start_s: np.ndarray, end_s: np.ndarray, knots: int = KNOTS) -> np.ndarray:
    """[n, knots] times at the centres of ``knots`` equal slices of each interval."""
    frac = (np.arange(knots) + 0.5) / knots
    return start_s[:, None] + (end_s - start_s)[:, None] * frac[None, :]


def predict_phone_mean(model: PhoneMean, phone, phone_class, start_s, end_s, times) -> np.ndarray:
    traj = np.stack([model.phones.get(str(p), model.classes.get(str(c), model.overall))
                     for p, c in zip(phone, phone_class)])            # [n, KNOTS, 15]
    kt = knot_times(np.asarray(start_s), np.asarray(end_s)).reshape(-1)
    vals = traj.reshape(-1, traj.shape[2])
    return np.column_stack([np.interp(times, kt, vals[:, j]) for j in range(vals.shape[1])])


@dataclass(frozen=True)
class FrameKnn:
    tree: cKDTree
    targets: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    basis: np.ndarray      # [d, n_components] PCA projection (k-d trees need few dimensions)
    k: int


def fit_frame_knn(features: np.ndarray, faps: np.ndarray, *, k: int = 5, components: int = 12) -> FrameKnn:
    """k-NN regression on the first ``components`` principal components of the MFCC window."""
    from scipy.spatial import cKDTree

    mean, std = features.mean(0), features.std(0) + 1e-9
    z = (features - mean) / std
    _, _, vt = np.linalg.svd(z[:: max(1, len(z) // 20000)], full_matrices=False)
    basis = vt[:components].T
    return FrameKnn(cKDTree(z @ basis), faps, mean, std, basis, k)


def predict_frame_knn(model: FrameKnn, features: np.ndarray) -> np.ndarray:
    _, idx = model.tree.query(((features - model.mean) / model.std) @ model.basis, k=model.k)
    idx = idx.reshape(len(features), -1)
    return _nanmean(model.targets[idx], axis=1)


@dataclass(frozen=True)
class Ridge:
    weights: np.ndarray    # [d + 1, 15]
    mean: np.ndarray
    std: np.ndarray


def fit_ridge(features: np.ndarray, faps: np.ndarray, *, lam: float = 10.0) -> Ridge:
    mean, std = features.mean(0), features.std(0) + 1e-9
    X = np.hstack([(features - mean) / std, np.ones((len(features), 1))])
    Y = np.nan_to_num(faps)
    reg = lam * np.eye(X.shape[1])
    reg[-1, -1] = 0.0
    W = np.linalg.solve(X.T @ X + reg, X.T @ Y)
    W[:, np.isnan(faps).all(axis=0)] = np.nan
    return Ridge(W, mean, std)


def predict_ridge(model: Ridge, features: np.ndarray) -> np.ndarray:
    X = np.hstack([(features - model.mean) / model.std, np.ones((len(features), 1))])
    return X @ model.weights


def predict_train_mean(faps: np.ndarray, n: int) -> np.ndarray:
    """The trivial predictor every baseline must beat: the training mean of each FAP."""
    return np.repeat(_nanmean(faps, axis=0)[None, :], n, axis=0)
