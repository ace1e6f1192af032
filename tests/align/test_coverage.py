"""Frame energies of the coverage checks: librosa's RMS, number for number, without librosa's
framing module (whose first import compiles numba kernels avdb never uses)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.align.coverage import frame_energy_db, frame_rms


@pytest.mark.xdist_group("librosa")
@pytest.mark.parametrize("n", [1, 513, 16000, 48123])
def test_frame_rms_is_librosas_bit_for_bit(n):
    librosa = pytest.importorskip("librosa")
    x = np.random.default_rng(n).normal(0, 0.2, n).astype(np.float32)
    want = librosa.feature.rms(y=x, frame_length=512, hop_length=160, center=True)[0]
    got = frame_rms(x, frame_length=512, hop=160)
    assert got.dtype == want.dtype and np.array_equal(got, want)


def test_a_tone_twice_as_loud_is_6_db_up_and_silence_is_the_floor():
    t = np.arange(16000) / 16000
    quiet = 0.1 * np.sin(2 * np.pi * 220 * t)
    db = frame_energy_db(np.concatenate([quiet, 2 * quiet, np.zeros(8000)]))
    assert len(db) == 1 + 40000 // 160
    assert abs(np.median(db[120:140]) - np.median(db[20:80]) - 6.02) < 0.05
    assert db[-10:].max() == pytest.approx(-200.0)
