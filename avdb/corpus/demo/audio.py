"""Audio of the demo talker: a source–filter synthesizer at 16 kHz.

Source: glottal pulses along an F0 contour (voiced sounds) and white noise (frication, bursts,
aspiration). Filter: per analysis frame, a cascade of formant resonators for the voiced part and a
band-pass envelope for the noise, applied in the STFT domain (hop 5 ms) so that formants move
smoothly through coarticulated transitions (formant targets blended like the visual dominance).
"""

from __future__ import annotations

import numpy as np

from avdb.corpus.demo.phoneset import PHONES

SR = 16000
HOP = 80
N_FFT = 512
BANDWIDTHS = (90.0, 110.0, 170.0)


def control_tracks(segments: list[tuple[str, float, float]], n_frames: int, rng: np.random.Generator):
    """Per-frame (hop 5 ms) formants, voicing, noise amplitude and noise band. Frame k of the
    centred STFT that :func:`synthesize` filters is centred at k · hop."""
    t = np.arange(n_frames) * HOP / SR
    starts = np.array([a for _, a, _ in segments])
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segments) - 1)
    specs = [PHONES[p] for p, _, _ in segments]
    seg_a = starts[idx]
    seg_b = np.array([b for _, _, b in segments])[idx]
    frac = np.clip((t - seg_a) / np.maximum(seg_b - seg_a, 1e-6), 0, 1)
    f_start = np.array([s.formants for s in specs])
    f_end = np.array([s.formants_end or s.formants for s in specs])
    target = f_start[idx] + (f_end[idx] - f_start[idx]) * frac[:, None]
    # Coarticulation: formants glide between targets (≈ 30 ms smoothing), stronger for vowels.
    k = 7
    kernel = np.hanning(k + 2)[1:-1]
    kernel /= kernel.sum()
    formants = np.column_stack([np.convolve(np.pad(target[:, i], k, mode="edge"), kernel, "same")[k:-k]
                                for i in range(3)])
    voiced = np.array([s.voiced for s in specs])[idx]
    noise = np.array([s.noise for s in specs])[idx].copy()
    nasal = np.array([s.nasal for s in specs])[idx]
    noise_c = np.array([s.noise_hz[0] for s in specs])[idx]
    noise_bw = np.array([s.noise_hz[1] for s in specs])[idx]
    stop = np.array([s.stop for s in specs])[idx]
    # Stops: closure (first 65 %), then a burst and frication decay.
    closure = stop & (frac < 0.65)
    voiced = np.where(closure, voiced * 0.25, voiced)
    noise = np.where(closure, 0.0, np.where(stop, noise * np.exp(-6 * (frac - 0.65)), noise))
    voiced = np.where(nasal, 0.5, voiced)
    amp_smooth = np.ones(3) / 3
    voiced = np.convolve(voiced, amp_smooth, "same")
    noise = np.convolve(noise, amp_smooth, "same")
    return t, formants, voiced, noise, noise_c, noise_bw, nasal


def f0_contour(n_samples: int, rng: np.random.Generator, base: float) -> np.ndarray:
    x = np.linspace(0, 1, n_samples)
    wobble = 6 * np.sin(2 * np.pi * (rng.uniform(1.5, 3) * x + rng.uniform(0, 1)))
    return base * (1.1 - 0.2 * x) + wobble


def resonance(freqs: np.ndarray, fc: np.ndarray, bw: float) -> np.ndarray:
    """|H| of a 2-pole resonator at centre ``fc`` [shape=(n_frames,)] over ``freqs`` (Hz)."""
    r = np.exp(-np.pi * bw / SR)
    w = 2 * np.pi * freqs[None, :] / SR
    th = 2 * np.pi * fc[:, None] / SR
    z1 = np.exp(-1j * w)
    h = (1 - 2 * r * np.cos(th) + r * r) / np.abs(1 - 2 * r * np.cos(th) * z1 + r * r * z1 * z1)
    return h


def _hann(n_fft: int) -> np.ndarray:
    from scipy.signal import get_window

    return get_window("hann", n_fft, fftbins=True)      # librosa.filters.get_window's (periodic) Hann


def stft(y: np.ndarray, *, n_fft: int = N_FFT, hop: int = HOP) -> np.ndarray:
    """librosa.stft(y, n_fft, hop_length, center=True) of float32 ``y``, step for step in numpy
    (zero-padded frames · periodic Hann, float64 FFT, stored as complex64): [n_fft // 2 + 1, frames]
    (the same numbers; tested). librosa's own first call compiles a dozen numba kernels the demo
    never uses, ≈ 15 s on a fresh install."""
    ypad = np.pad(np.asarray(y), n_fft // 2)
    frames = np.lib.stride_tricks.sliding_window_view(ypad, n_fft)[::hop]
    return np.fft.rfft(_hann(n_fft) * frames, axis=1).astype(np.complex64).T


def istft(S: np.ndarray, *, n: int, n_fft: int = N_FFT, hop: int = HOP) -> np.ndarray:
    """librosa.istft(S, n_fft, hop_length, length=n) (centred) step for step in numpy: windowed
    inverse FFTs overlap-added in frame order, divided by the window's sum-square envelope where it
    is above the smallest normal number (the same numbers; tested)."""
    window = _hann(n_fft)
    n_frames = min(S.shape[1], int(np.ceil((n + 2 * (n_fft // 2)) / hop)))
    real = np.float32 if S.dtype == np.complex64 else np.float64
    frames = window[:, None] * np.fft.irfft(S[:, :n_frames], n=n_fft, axis=0)
    total = n_fft + hop * (n_frames - 1)
    y = np.zeros(max(total, n + n_fft // 2), dtype=real)
    envelope = np.zeros(total, dtype=real)
    for k in range(n_frames):
        y[k * hop:k * hop + n_fft] += frames[:, k]
        envelope[k * hop:k * hop + n_fft] += window ** 2
    y = y[n_fft // 2:n_fft // 2 + n]
    envelope = np.pad(envelope[n_fft // 2:], (0, max(0, n - (total - n_fft // 2))))[:n]
    nonzero = envelope > np.finfo(envelope.dtype).tiny
    y[nonzero] /= envelope[nonzero]
    return y


def synthesize(segments: list[tuple[str, float, float]], duration_s: float,
               rng: np.random.Generator, *, f0: float = 120.0) -> np.ndarray:
    """Speech samples [shape=(round(duration_s·16000),)] for ``segments``."""
    n = int(round(duration_s * SR))
    pitch = f0_contour(n, rng, f0)
    phase = np.cumsum(pitch / SR)
    pulses = np.diff(np.floor(phase), prepend=0.0)
    glottal = np.convolve(pulses, np.hanning(24), mode="same")
    noise = rng.normal(0, 0.3, n)
    V = stft(glottal.astype(np.float32))
    N = stft(noise.astype(np.float32))
    n_frames = V.shape[1]
    _, formants, voiced, namp, nc, nbw, nasal = control_tracks(segments, n_frames, rng)
    freqs = np.linspace(0, SR / 2, V.shape[0])
    hv = np.ones((n_frames, len(freqs)))
    for i in range(3):
        hv *= resonance(freqs, formants[:, i], BANDWIDTHS[i] * (2.0 if i == 0 else 1.0) * np.where(nasal, 1.5, 1.0).mean())
    hv *= np.where(nasal[:, None], np.exp(-freqs[None, :] / 800.0) * 3, 1.0)
    hv /= (1 + freqs[None, :] / 300.0)  # spectral tilt
    band = np.exp(-0.5 * ((freqs[None, :] - nc[:, None]) / np.maximum(nbw[:, None], 1.0)) ** 2)
    band = np.where((nc == 0)[:, None], hv / (hv.max(axis=1, keepdims=True) + 1e-9), band)
    Y = V * (hv * voiced[:, None]).T * 0.02 + N * (band * namp[:, None]).T
    y = istft(Y, n=n)
    y += rng.normal(0, 1e-4, n)
    return (0.5 * y / (np.abs(y).max() + 1e-9)).astype(np.float32)
