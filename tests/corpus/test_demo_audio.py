"""The demo talker's STFT and its inverse are librosa's, number for number (they are written in numpy
because librosa's first call compiles numba kernels the demo never uses: ≈ 15 s on a fresh install)."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from avdb.corpus.demo.audio import HOP, N_FFT, istft, stft


@pytest.mark.xdist_group("librosa")
@pytest.mark.parametrize("n", [100, 512, 1001, 23457])
def test_stft_and_istft_are_librosas_bit_for_bit(n):
    librosa = pytest.importorskip("librosa")
    rng = np.random.default_rng(n)
    x = rng.normal(0, 0.3, n).astype(np.float32)
    with pytest.warns(UserWarning) if n < N_FFT else contextlib.nullcontext():   # librosa warns of a short signal
        ref = librosa.stft(x, n_fft=N_FFT, hop_length=HOP, center=True)
    S = stft(x)
    assert S.dtype == ref.dtype == np.complex64 and np.array_equal(S, ref)
    mixed = S * rng.uniform(0, 1, S.shape)              # complex128, as the synthesizer's filtered spectrum
    for spec in (S, mixed):
        y, want = istft(spec, n=n), librosa.istft(spec, n_fft=N_FFT, hop_length=HOP, length=n)
        assert y.dtype == want.dtype and y.shape == (n,) and np.array_equal(y, want)


def test_istft_gives_back_the_signal_stft_analysed():
    x = np.random.default_rng(0).normal(0, 0.3, 8000).astype(np.float32)
    assert np.abs(istft(stft(x), n=len(x)) - x).max() < 1e-5
