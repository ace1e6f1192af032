"""WAV reading: any rate and channel count → 16 kHz mono float32."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avdb.errors import InputError

TARGET_RATE = 16000


@dataclass(frozen=True)
class Audio:
    """Mono speech at ``rate`` Hz. ``source_rate`` is the file's own rate."""

    samples: np.ndarray   # [shape=(n,)] float32 in [-1, 1]
    rate: int
    source_rate: int

    @property
    def duration_s(self) -> float:
        return len(self.samples) / self.rate


def read_wav(path: str | Path, *, rate: int = TARGET_RATE) -> Audio:
    """Read ``path``, mix to mono and resample to ``rate`` (soxr, through librosa)."""
    import soundfile as sf

    try:
        data, sr = sf.read(str(path), dtype="float32", always_2d=True)
    except Exception as exc:
        raise InputError(path, f"not a readable audio file ({exc})",
                         fix="re-export it as PCM WAV") from None
    if data.shape[0] == 0:
        raise InputError(path, "audio file holds no samples", fix="re-record or re-export it")
    mono = data.mean(axis=1)
    if not np.all(np.isfinite(mono)):
        raise InputError(path, "audio holds non-finite samples", fix="re-export it as PCM WAV")
    return Audio(resample(mono, sr, rate), rate, int(sr))


def resample(x: np.ndarray, sr_in: int, sr_out: int) -> np.ndarray:
    if sr_in == sr_out:
        return np.ascontiguousarray(x, dtype=np.float32)
    import soxr

    return soxr.resample(x.astype(np.float32), sr_in, sr_out).astype(np.float32)


def write_wav(path: str | Path, samples: np.ndarray, rate: int = TARGET_RATE) -> None:
    import soundfile as sf

    sf.write(str(path), np.clip(samples, -1, 1), rate, subtype="PCM_16")
