"""MFCC analysis (paper §2.3) with librosa."""

from __future__ import annotations

import numpy as np

from avdb.config import MfccConfig


def mfcc(samples: np.ndarray, *, cfg: MfccConfig = MfccConfig()) -> tuple[np.ndarray, np.ndarray]:
    """MFCCs c1…c16 of a 16 kHz signal.

    Parameters
    ----------
    samples : [shape=(n,)] float mono speech at ``cfg.sample_rate``.

    Returns
    -------
    t_s : [shape=(n_frames,)] frame times in seconds (centre of the 27 ms window, k · hop).
    coeffs : [shape=(n_frames, n_mfcc)] float32, c0 dropped, *not* mean-subtracted.
    """
    import librosa

    sr = cfg.sample_rate
    win = int(round(cfg.window_s * sr))
    hop = int(round(cfg.hop_s * sr))
    n_fft = 1 << (win - 1).bit_length()
    y = np.asarray(samples, dtype=np.float32)
    m = librosa.feature.mfcc(y=y, sr=sr, n_mfcc=cfg.n_mfcc + 1, n_fft=n_fft, win_length=win,
                             hop_length=hop, n_mels=cfg.n_mels, fmin=cfg.fmin,
                             fmax=min(cfg.fmax, sr / 2), center=True)
    coeffs = m[1:].T.astype(np.float32)
    t_s = np.arange(coeffs.shape[0]) * hop / sr
    return t_s, coeffs


def cepstral_mean_subtraction(coeffs: np.ndarray) -> np.ndarray:
    """Per-take cepstral mean subtraction. [shape=(n_frames, n_mfcc)] → same shape."""
    return (coeffs - coeffs.mean(axis=0, keepdims=True)).astype(np.float32)
