"""MFCC analysis (paper §2.3): librosa's steps, with librosa's window, mel and DCT bases.

:func:`analysis_basis` builds the three matrices once per configuration with librosa and scipy
(the well-kept implementations); :func:`mfcc` then needs numpy only — a cold ``avdb synth`` that is
handed a stored basis never imports librosa (1 s of a 1 s budget, measured).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from avdb.config import MfccConfig


@dataclass(frozen=True)
class AnalysisBasis:
    """What :func:`mfcc` multiplies by: the STFT window, the mel filter bank, the DCT-II rows."""

    window: np.ndarray    # [n_fft] float64, periodic Hann of the 27 ms window, centred (librosa)
    mel: np.ndarray       # [n_mels, n_fft // 2 + 1] float32 (librosa.filters.mel, Slaney)
    dct: np.ndarray       # [n_mfcc + 1, n_mels] float64 (scipy.fft.dct type II, ortho)
    hop: int              # samples


@functools.lru_cache(maxsize=8)
def analysis_basis(cfg: MfccConfig = MfccConfig()) -> AnalysisBasis:
    """The bases of ``cfg``, built by librosa / scipy (≈ 1 s of imports, once per process)."""
    import librosa
    import scipy.fft

    sr = cfg.sample_rate
    win = int(round(cfg.window_s * sr))
    n_fft = 1 << (win - 1).bit_length()
    lpad = (n_fft - win) // 2      # librosa.util.pad_center's zeros (that module compiles numba kernels on import)
    window = np.pad(librosa.filters.get_window("hann", win, fftbins=True), (lpad, n_fft - win - lpad))
    mel = librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=cfg.n_mels, fmin=cfg.fmin, fmax=min(cfg.fmax, sr / 2))
    dct = scipy.fft.dct(np.eye(cfg.n_mels), axis=0, type=2, norm="ortho")[: cfg.n_mfcc + 1]
    return AnalysisBasis(np.asarray(window, np.float64), mel.astype(np.float32), dct, int(round(cfg.hop_s * sr)))


def mfcc(samples: np.ndarray, *, cfg: MfccConfig = MfccConfig(), top_db: float = 80.0,
         basis: AnalysisBasis | None = None) -> tuple[np.ndarray, np.ndarray]:
    """MFCCs c1…c16 of a 16 kHz signal: librosa.feature.mfcc's steps (centred STFT with zero
    padding, power mel spectrogram, dB floored ``top_db`` below the maximum, DCT-II ortho).

    Parameters
    ----------
    samples : [shape=(n,)] float mono speech at ``cfg.sample_rate``.
    top_db : floor of the log-mel spectrum, dB below its maximum (librosa's default 80).
    basis : the bases of ``cfg`` (default :func:`analysis_basis`; pass a stored one to stay
        numpy-only).

    Returns
    -------
    t_s : [shape=(n_frames,)] frame times in seconds (centre of the 27 ms window, k · hop).
    coeffs : [shape=(n_frames, n_mfcc)] float32, c0 dropped, *not* mean-subtracted.
    """
    b = basis or analysis_basis(cfg)
    n_fft, hop = len(b.window), b.hop
    y = np.asarray(samples, dtype=np.float32)
    y = np.pad(y, n_fft // 2)                                     # center=True, pad_mode="constant"
    n_frames = 1 + (len(y) - n_fft) // hop
    frames = np.lib.stride_tricks.sliding_window_view(y, n_fft)[::hop][:n_frames]
    spec = np.fft.rfft(b.window * frames, axis=1).astype(np.complex64)   # librosa's dtype
    power = (np.abs(spec) ** 2).T                                 # [n_fft/2 + 1, n_frames]
    mel = b.mel @ power
    db = 10.0 * np.log10(np.maximum(1e-10, mel))                  # power_to_db, ref 1, amin 1e-10
    db = np.maximum(db, db.max() - top_db)
    coeffs = (b.dct @ db)[1:].T.astype(np.float32)
    return np.arange(coeffs.shape[0]) * hop / cfg.sample_rate, coeffs


def cepstral_mean_subtraction(coeffs: np.ndarray) -> np.ndarray:
    """Per-take cepstral mean subtraction. [shape=(n_frames, n_mfcc)] → same shape."""
    return (coeffs - coeffs.mean(axis=0, keepdims=True)).astype(np.float32)


def take_mfcc(samples: np.ndarray, *, cfg: MfccConfig = MfccConfig(), top_db: float = 80.0,
              basis: AnalysisBasis | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mfcc` then per-take :func:`cepstral_mean_subtraction`: the features every take and
    every new recording get. Returns (t_s [n_frames], coeffs [n_frames, n_mfcc])."""
    t_s, coeffs = mfcc(samples, cfg=cfg, top_db=top_db, basis=basis)
    return t_s, cepstral_mean_subtraction(coeffs)
