"""MFCC analysis (paper §2.3) with librosa."""

from __future__ import annotations

import functools

import numpy as np

from avdb.config import MfccConfig


def mfcc(samples: np.ndarray, *, cfg: MfccConfig = MfccConfig(), top_db: float = 80.0) -> tuple[np.ndarray, np.ndarray]:
    """MFCCs c1…c16 of a 16 kHz signal.

    Parameters
    ----------
    samples : [shape=(n,)] float mono speech at ``cfg.sample_rate``.
    top_db : floor of the log-mel spectrum, dB below its maximum (librosa's default 80).

    Returns
    -------
    t_s : [shape=(n_frames,)] frame times in seconds (centre of the 27 ms window, k · hop).
    coeffs : [shape=(n_frames, n_mfcc)] float32, c0 dropped, *not* mean-subtracted.
    """
    import librosa
    import scipy.fft

    sr = cfg.sample_rate
    win = int(round(cfg.window_s * sr))
    hop = int(round(cfg.hop_s * sr))
    n_fft = 1 << (win - 1).bit_length()
    y = np.asarray(samples, dtype=np.float32)
    # librosa.feature.mfcc's own steps (power mel spectrogram → dB → DCT-II, ortho), with the
    # mel filter bank built once per configuration instead of once per call.
    power = np.abs(librosa.stft(y, n_fft=n_fft, hop_length=hop, win_length=win, center=True)) ** 2
    mel = _mel_basis(sr, n_fft, cfg.n_mels, cfg.fmin, min(cfg.fmax, sr / 2)) @ power
    m = scipy.fft.dct(librosa.power_to_db(mel, top_db=top_db), axis=0, type=2, norm="ortho")[: cfg.n_mfcc + 1]
    coeffs = m[1:].T.astype(np.float32)
    t_s = np.arange(coeffs.shape[0]) * hop / sr
    return t_s, coeffs


@functools.lru_cache(maxsize=8)
def _mel_basis(sr: int, n_fft: int, n_mels: int, fmin: float, fmax: float) -> np.ndarray:
    import librosa

    return librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=n_mels, fmin=fmin, fmax=fmax)


def cepstral_mean_subtraction(coeffs: np.ndarray) -> np.ndarray:
    """Per-take cepstral mean subtraction. [shape=(n_frames, n_mfcc)] → same shape."""
    return (coeffs - coeffs.mean(axis=0, keepdims=True)).astype(np.float32)


def take_mfcc(samples: np.ndarray, *, cfg: MfccConfig = MfccConfig(),
              top_db: float = 80.0) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mfcc` then per-take :func:`cepstral_mean_subtraction`: the features every take and
    every new recording get. Returns (t_s [n_frames], coeffs [n_frames, n_mfcc])."""
    t_s, coeffs = mfcc(samples, cfg=cfg, top_db=top_db)
    return t_s, cepstral_mean_subtraction(coeffs)
