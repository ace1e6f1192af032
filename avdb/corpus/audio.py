"""Audio reading: any rate and channel count → 16 kHz mono float32.

WAV, FLAC, OGG and MP3 are read with ``soundfile`` (libsndfile); what it cannot open, such as the
AAC of an ``.m4a`` or the sound track of a video (``.mp4``, ``.mov``, ``.webm``), is decoded with PyAV
(FFmpeg), avdb's video library."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avdb.config import LIMITS, InputLimits
from avdb.corpus.files import check_file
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


def read_wav(path: str | Path, *, rate: int = TARGET_RATE, limits: InputLimits = LIMITS) -> Audio:
    """Read ``path``, mix to mono and resample to ``rate`` (soxr, through librosa).

    Only a regular file is opened; its rate, length and sample values are checked (see
    :func:`check_audio`) before anything is resampled."""
    data, sr = read_samples(path, limits=limits)
    mono = check_audio(path, data, sr, limits)
    return Audio(resample(mono, sr, rate), rate, int(sr))


def read_samples(path: str | Path, *, limits: InputLimits = LIMITS) -> tuple[np.ndarray, int]:
    """The samples [n, channels] float32 and rate of an audio file, its header checked first
    (a regular file, a speech sample rate, at most ``limits.max_take_s`` long)."""
    import soundfile as sf

    check_file(path, limit=limits.max_audio_bytes, what="audio file")
    try:
        f = sf.SoundFile(str(path))
    except Exception as exc:
        decoded = _decode_with_av(path, limits=limits)
        if decoded is not None:
            return decoded
        raise InputError(path, f"not a readable audio file ({_reason(exc)})",
                         fix="re-export it as PCM WAV") from None
    with f:
        check_rate(path, f.samplerate, limits)
        if f.frames > limits.max_take_s * f.samplerate:
            raise InputError(path, f"audio is {f.frames / f.samplerate:.0f} s long; the limit for one take "
                             f"is {limits.max_take_s:g} s", fix="split the recording into shorter takes")
        try:
            data = f.read(dtype="float32", always_2d=True)
        except Exception as exc:
            raise InputError(path, f"not a readable audio file ({_reason(exc)})",
                             fix="re-export it as PCM WAV") from None
        return data, int(f.samplerate)


def audio_duration_s(path: str | Path, *, default: float) -> float:
    """The length (s) of a recording the synthesizer has read already: from its header, else
    decoded (an ``.m4a``); ``default`` if it cannot be read now."""
    import soundfile as sf

    try:
        return float(sf.info(str(path)).duration)
    except Exception:
        pass
    try:
        x, sr = read_samples(path)
    except InputError:
        return default
    return len(x) / sr


# FFmpeg's names of the containers whose video stream really is a video (raw bytes and text files
# open as "image2" or "tty" pictures: those are left to libsndfile's own message)
VIDEO_CONTAINERS = frozenset({"mov", "mp4", "m4a", "matroska", "webm", "avi", "flv", "mpeg", "mpegts", "ogg", "asf"})


def _decode_with_av(path: str | Path, *, limits: InputLimits) -> tuple[np.ndarray, int] | None:
    """The first audio stream of a file FFmpeg can open (samples [n, channels] float32, its rate),
    or None when FFmpeg cannot open it or it holds no audio stream. Its rate and length are
    checked as :func:`read_samples` checks a WAV's, the length while decoding."""
    import av

    try:
        container = av.open(str(path), metadata_errors="ignore")
    except Exception:                              # not a container FFmpeg knows either
        return None
    with container:
        if not container.streams.audio:
            formats = set(container.format.name.split(","))
            if container.streams.video and formats & VIDEO_CONTAINERS:    # (FFmpeg reads raw bytes as pictures)
                raise InputError(path, "a video without a sound track", fix="give a recording of the voice")
            return None
        stream = container.streams.audio[0]
        codec = stream.codec_context
        if codec is None:                          # a stream FFmpeg found but has no decoder for
            raise InputError(path, "not a readable audio file (its sound track has no known codec)",
                             fix="re-export it as PCM WAV")
        rate = int(codec.sample_rate or 0)
        check_rate(path, rate, limits)
        try:
            chunks = _decoded(container, stream, rate=rate, most=int(limits.max_take_s * rate))
        except Exception as exc:                   # FFmpeg's errors, or a stream PyAV cannot convert
            raise InputError(path, f"its {codec.name} audio cannot be decoded "
                             f"({exc.__class__.__name__}: {str(exc)[:120]})", fix="re-export it as PCM WAV") from None
        if chunks is None:
            raise InputError(path, f"audio is longer than {limits.max_take_s:g} s, the limit for one take",
                             fix="split the recording into shorter takes")
        # the container's own length (its edit list): AAC pads its last frame
        n = int(round(float(stream.duration * stream.time_base) * rate)) if stream.duration and stream.time_base else 0
    if not chunks:
        raise InputError(path, "audio file holds no samples", fix="re-record or re-export it")
    samples = np.concatenate(chunks, axis=1).T
    samples = samples[:n] if 0 < n < len(samples) else samples
    return np.ascontiguousarray(samples, dtype=np.float32), rate


def _decoded(container, stream, *, rate: int, most: int) -> list[np.ndarray] | None:
    """Planar float32 blocks [channels, samples] of ``stream``; None past ``most`` samples."""
    import av

    resampler = av.AudioResampler(format="fltp", layout=stream.codec_context.layout, rate=rate)
    chunks, n = [], 0
    for frame in container.decode(stream):
        for out in resampler.resample(frame):
            chunks.append(out.to_ndarray())
            n += chunks[-1].shape[1]
        if n > most:
            return None
    chunks += [out.to_ndarray() for out in resampler.resample(None)]
    return chunks


def _reason(exc: Exception) -> str:
    text = str(exc).strip().splitlines()[-1] if str(exc).strip() else exc.__class__.__name__
    return text.replace("Error opening ", "").strip()


def check_rate(path, sr, limits: InputLimits = LIMITS) -> None:
    if not limits.min_audio_rate <= sr <= limits.max_audio_rate:
        raise InputError(path, f"sample rate {sr} Hz is outside {limits.min_audio_rate}…{limits.max_audio_rate} Hz",
                         fix="check the header; re-export the recording at 16 kHz or more")


def check_audio(path, data: np.ndarray, sr: int, limits: InputLimits = LIMITS) -> np.ndarray:
    """Mono float32 of ``data`` [n] or [n, channels], after checking its rate, length and values."""
    check_rate(path, sr, limits)
    data = np.asarray(data)
    if data.ndim not in (1, 2) or data.size == 0 or data.shape[0] == 0:
        raise InputError(path, "audio file holds no samples", fix="re-record or re-export it")
    if data.shape[0] > limits.max_take_s * sr:
        raise InputError(path, f"audio is {data.shape[0] / sr:.0f} s long; the limit for one take "
                         f"is {limits.max_take_s:g} s", fix="split the recording into shorter takes")
    frames = data.reshape(data.shape[0], -1)
    if frames.shape[1] == 1:                  # mono: the mean of one channel is that channel
        mono = frames[:, 0]
    else:
        with np.errstate(all="ignore"):
            mono = frames.astype(np.float64).mean(axis=1)
    if not np.all(np.isfinite(mono)):
        raise InputError(path, "audio holds non-finite samples", fix="re-export it as PCM WAV")
    peak = float(np.abs(mono).max())
    if peak > limits.max_sample_abs:
        raise InputError(path, f"audio samples reach {peak:.3g}; full scale is 1 (at most "
                         f"{limits.max_sample_abs:g} accepted)", fix="re-export it as PCM WAV or normalise it")
    return mono.astype(np.float32)


def resample(x: np.ndarray, sr_in: int, sr_out: int) -> np.ndarray:
    if sr_in == sr_out:
        return np.ascontiguousarray(x, dtype=np.float32)
    import soxr

    return soxr.resample(x.astype(np.float32), sr_in, sr_out).astype(np.float32)


def write_wav(path: str | Path, samples: np.ndarray, rate: int = TARGET_RATE) -> None:
    import soundfile as sf

    sf.write(str(path), np.clip(samples, -1, 1), rate, subtype="PCM_16")
