"""Is this voice one of the store's speakers? (``--aligner auto``, issue 23 Build 2.)

The corpus aligner knows the store's own speakers only; every other voice goes to the generic
front end. The choice is made from the audio, by a speaker model of the classic kind (Reynolds,
Quatieri & Dunn 2000, without the background model, which a one-speaker store cannot have):

- one diagonal-covariance Gaussian mixture per speaker over the speaker's MFCC frames (c1…c16,
  per-take cepstral mean subtracted, as the store keeps them);
- an utterance's score for a speaker is the mean log-likelihood of its frames (nats per frame);
- each speaker's acceptance threshold is calibrated on held-out takes of that same speaker (every
  ``speaker_holdout``-th take is left out of a first fit and scored by it, in stretches of
  ``speaker_segment_s``, as short as an input may be; foreign voices are never used): the lowest
  held-out score minus ``speaker_margin`` times the spread of those scores;
- :func:`identify` picks the best-scoring speaker and accepts it only at or above its threshold.

The fitted model is plain numpy arrays (:meth:`SpeakerModel.to_arrays` / :meth:`from_arrays`), to
be kept in the store's statistics cache: no pickle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avdb.config import GenericConfig
from avdb.errors import AvdbError


@dataclass(frozen=True)
class SpeakerModel:
    """Per speaker s: mixture ``weights`` [S, K], ``means`` and ``variances`` [S, K, D], and the
    acceptance ``thresholds`` [S] (nats per frame) with the held-out scores they came from
    (``holdout_low``, ``holdout_median`` [S])."""

    speakers: tuple[str, ...]
    weights: np.ndarray
    means: np.ndarray
    variances: np.ndarray
    thresholds: np.ndarray
    holdout_low: np.ndarray
    holdout_median: np.ndarray

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays (names: ``speakers`` as a unicode array, the rest float64)."""
        return {"speakers": np.array(self.speakers, dtype=str), "weights": self.weights, "means": self.means,
                "variances": self.variances, "thresholds": self.thresholds, "holdout_low": self.holdout_low,
                "holdout_median": self.holdout_median}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> SpeakerModel:
        names = ("weights", "means", "variances", "thresholds", "holdout_low", "holdout_median")
        missing = [k for k in ("speakers", *names) if k not in arrays]
        if missing:
            raise AvdbError(f"the stored speaker model lacks {', '.join(missing)}: rebuild it (re-run featurize)")
        return cls(tuple(str(s) for s in np.asarray(arrays["speakers"]).reshape(-1)),
                   *(np.asarray(arrays[k], dtype=np.float64) for k in names))


@dataclass(frozen=True)
class Identification:
    """The verdict of :func:`identify`: the store's ``speaker`` the voice is (None: none of them),
    its ``score`` and ``threshold`` (nats per frame), the best-scoring ``candidate`` and a
    one-line ``reason``."""

    speaker: str | None
    candidate: str
    score: float
    threshold: float
    reason: str


def _gmm(frames: np.ndarray, components: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from sklearn.mixture import GaussianMixture

    k = int(max(1, min(components, len(frames) // 20)))
    g = GaussianMixture(k, covariance_type="diag", reg_covar=1e-3, max_iter=200, random_state=seed)
    g.fit(frames)
    return g.weights_, g.means_, g.covariances_


def _subsample(frames: np.ndarray, limit: int, seed: int) -> np.ndarray:
    if len(frames) <= limit:
        return frames
    return frames[np.sort(np.random.default_rng(seed).choice(len(frames), limit, replace=False))]


def frame_loglik(weights: np.ndarray, means: np.ndarray, variances: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Log-likelihood [shape=(n_frames,)] of each row of ``x`` [n_frames, D] under one diagonal
    mixture (``weights`` [K], ``means`` and ``variances`` [K, D])."""
    x = np.asarray(x, np.float64)
    inv = 1.0 / variances                                                # [K, D]
    const = np.log(weights) - 0.5 * (np.log(2 * np.pi * variances).sum(axis=1))
    quad = (x * x) @ inv.T - 2 * x @ (means * inv).T + (means * means * inv).sum(axis=1)   # [T, K]
    a = const - 0.5 * quad
    m = a.max(axis=1, keepdims=True)
    return (m + np.log(np.exp(a - m).sum(axis=1, keepdims=True)))[:, 0]


def scores(model: SpeakerModel, mfcc: np.ndarray) -> np.ndarray:
    """Mean log-likelihood per frame [shape=(S,)] of ``mfcc`` [n_frames, D] under each speaker."""
    x = _frames(mfcc, model.means.shape[2])
    return np.array([frame_loglik(model.weights[s], model.means[s], model.variances[s], x).mean()
                     for s in range(len(model.speakers))])


def _segment_scores(frame_scores: list[np.ndarray], frames: int) -> np.ndarray:
    """Mean score of every stretch of ``frames`` frames (a short input's length) of each held-out
    array: a short recording scores more variably than a long one, so the threshold is set on
    stretches as short as the inputs it must accept, not on whole sentences."""
    out: list[float] = []
    for f in frame_scores:
        n = max(1, len(f) // frames)
        out.extend(part.mean() for part in np.array_split(f, n) if len(part))
    return np.array(out)


def _frames(mfcc: np.ndarray, dim: int) -> np.ndarray:
    x = np.asarray(mfcc, np.float64)
    if x.ndim != 2 or x.shape[1] != dim or len(x) == 0:
        raise AvdbError(f"mfcc.shape={x.shape} must be (n_frames, {dim}) with n_frames ≥ 1")
    return x[np.isfinite(x).all(axis=1)]


def fit_speakers(takes: dict[str, list[np.ndarray]], *, cfg: GenericConfig = GenericConfig()) -> SpeakerModel:
    """A :class:`SpeakerModel` from ``takes``: speaker → one MFCC array [n_frames, D] per take.

    Each speaker needs at least two takes (one to hold out): a speaker with fewer gets the
    lowest score of its own frames as threshold, less the margin."""
    if not takes:
        raise AvdbError("no speaker to model: the store has no takes with MFCC frames")
    names = tuple(sorted(takes))
    fitted, lows, medians, thresholds = [], [], [], []
    for i, name in enumerate(names):
        arrays = [np.asarray(a, np.float64) for a in takes[name] if len(a)]
        if not arrays:
            raise AvdbError(f"speaker {name!r} has no MFCC frames")
        held = [a for k, a in enumerate(arrays) if k % cfg.speaker_holdout == cfg.speaker_holdout - 1]
        kept = [a for a in arrays if all(a is not h for h in held)] or arrays
        if held and kept is not arrays:
            first = _gmm(_subsample(np.vstack(kept), cfg.speaker_max_frames, i), cfg.speaker_components, i)
            s = _segment_scores([frame_loglik(*first, a) for a in held], cfg.speaker_segment_frames)
        else:
            w, m, v = _gmm(_subsample(np.vstack(arrays), cfg.speaker_max_frames, i), cfg.speaker_components, i)
            s = np.array([frame_loglik(w, m, v, a).mean() for a in arrays])
        fitted.append(_gmm(_subsample(np.vstack(arrays), cfg.speaker_max_frames, i), cfg.speaker_components, i))
        low, med = float(s.min()), float(np.median(s))
        spread = max(float(np.median(np.abs(s - med))), cfg.speaker_min_spread)
        lows.append(low)
        medians.append(med)
        thresholds.append(low - cfg.speaker_margin * spread)
    K = max(len(w) for w, _, _ in fitted)
    D = fitted[0][1].shape[1]
    W, M, V = np.full((len(names), K), 1e-300), np.zeros((len(names), K, D)), np.ones((len(names), K, D))
    for k, (w, m, v) in enumerate(fitted):
        W[k, :len(w)], M[k, :len(w)], V[k, :len(w)] = w, m, v
    return SpeakerModel(names, W, M, V, np.array(thresholds), np.array(lows), np.array(medians))


def cepstral_spread(model: SpeakerModel, mfcc: np.ndarray) -> np.ndarray:
    """[S] mean over dimensions of log(std of ``mfcc`` / std of speaker s's mixture): about 0 for
    the speaker's own recordings; far below 0 for stationary noise, whose per-take CMS cepstra sit
    still at the mixture's centre (where a mean log-likelihood alone would score it well)."""
    x = _frames(mfcc, model.means.shape[2])
    w, mu, var = model.weights[:, :, None], model.means, model.variances
    mean = (w * mu).sum(axis=1)
    total = np.maximum((w * (var + mu * mu)).sum(axis=1) - mean * mean, 1e-12)      # [S, D]
    return np.log(np.maximum(x.std(axis=0), 1e-9)[None, :] / np.sqrt(total)).mean(axis=1)


def identify(model: SpeakerModel, mfcc: np.ndarray, *, cfg: GenericConfig = GenericConfig()) -> Identification:
    """Which of the store's speakers ``mfcc`` [n_frames, D] (per-take CMS MFCCs of the whole
    recording) comes from, or None (see the module docstring): the best-scoring speaker, when its
    score reaches its threshold and the recording's cepstra spread as that speaker's do
    (:func:`cepstral_spread` within ``cfg.speaker_max_spread`` of 0)."""
    sc = scores(model, mfcc)
    best = int(np.argmax(sc))
    name, score, thr = model.speakers[best], float(sc[best]), float(model.thresholds[best])
    spread = float(cepstral_spread(model, mfcc)[best])
    if score >= thr and abs(spread) <= cfg.speaker_max_spread:
        return Identification(name, name, score, thr, f"the voice matches the store's speaker {name!r} "
                              f"(score {score:.1f} ≥ its threshold {thr:.1f} nats per frame)")
    why = (f"score {score:.1f} < its threshold {thr:.1f} nats per frame" if score < thr else
           f"its cepstra spread {np.exp(spread):.2f}× as much as the speaker's")
    return Identification(None, name, score, thr, f"the voice is none of the store's speakers (closest: {name!r}, "
                          f"{why})")
