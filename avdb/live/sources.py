"""Audio into ``avdb stream``: a WAV (read at real time, or as fast as possible with ``--no-pace``),
raw 16 kHz s16le PCM on standard input (``-``), or a microphone (``mic``, ``mic:DEVICE``; the
optional extra ``avdb[mic]`` installs ``sounddevice``).

Every source yields float32 chunks (16 kHz mono, full scale 1) and sets ``origin``, the wall clock
(``time.perf_counter``) at which audio time 0 arrived: a frame's latency is measured from
``origin + t``, so large chunks cannot hide it.
"""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from avdb.errors import AvdbError

RATE = 16000


class WavSource:
    """A recording, resampled to 16 kHz mono; ``pace``: audio is handed over as it would have been
    heard (real time) — every ``chunk_s``, all the samples heard since the last hand-over (more than
    a chunk when the reader fell behind, as a microphone's buffer would hold) — else in chunks as
    fast as they are taken."""

    def __init__(self, path: str | Path, *, chunk_s: float = 0.02, pace: bool = True):
        from avdb.corpus.audio import read_wav

        self.name = str(path)
        self.samples = read_wav(path).samples
        self.chunk = max(1, int(round(chunk_s * RATE)))
        self.paced = pace
        self.origin: float | None = None
        self.duration_s = len(self.samples) / RATE

    def chunks(self) -> Iterator[np.ndarray]:
        self.origin = time.perf_counter()
        n, a = len(self.samples), 0
        while a < n:
            b = min(a + self.chunk, n)
            if self.paced:
                wait = self.origin + b / RATE - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                heard = int((time.perf_counter() - self.origin) * RATE) // self.chunk * self.chunk
                b = min(max(b, heard), n)
            yield self.samples[a:b]
            a = b


# the first bytes of the audio files a user may pipe by mistake into `avdb stream -`
_MAGIC = ((0, b"RIFF", "a WAV"), (0, b"fLaC", "a FLAC"), (0, b"OggS", "an OGG"), (0, b"ID3", "an MP3"),
          (4, b"ftyp", "an MP4/M4A"), (0, b"\x1aE\xdf\xa3", "a WebM/Matroska"), (0, b"FORM", "an AIFF"))


def container_of(head: bytes) -> str | None:
    """``"a WAV"``, ``"an MP4/M4A"`` … when ``head`` (a stream's first 12 bytes) starts a file of
    that kind by its 4-byte signature, else None (raw samples)."""
    for at, magic, kind in _MAGIC:
        if head[at:at + len(magic)] == magic and (magic != b"RIFF" or head[8:12] == b"WAVE"):
            return kind
    return None             # (an MP3 without its ID3 tag starts like samples could: not guessed)


class PcmSource:
    """Raw signed 16-bit little-endian mono PCM at 16 kHz from a binary stream (standard input).
    The producer sets the pace; ``origin`` is when the first chunk arrived, less its duration."""

    def __init__(self, stream=None, *, chunk_s: float = 0.02, name: str = "standard input"):
        self.stream = stream if stream is not None else sys.stdin.buffer
        self.name = name
        self.chunk_bytes = 2 * max(1, int(round(chunk_s * RATE)))
        self.paced = not _is_regular_file(self.stream)    # `< raw.pcm` arrives at once: no clock to be late against
        self.origin: float | None = None
        self.duration_s = None

    def chunks(self) -> Iterator[np.ndarray]:
        rest, first = b"", True
        while True:
            data = self.stream.read(self.chunk_bytes - len(rest))
            if not data:
                if first:                  # (it counted as a stream of no audio, exit 0)
                    raise AvdbError(f"{self.name}: no audio arrived (it ended at once) — pipe raw 16 kHz mono "
                                    "s16le PCM into `avdb stream -`, or give a WAV file")
                break
            if first:
                first = False
                while len(data) < 12 and (more := self.stream.read(12 - len(data))):
                    data += more
                kind = container_of(data)
                if kind is not None:             # (read as samples, header and all)
                    raise AvdbError(f"{self.name}: it carries {kind} file, and `-` reads raw 16 kHz mono s16le "
                                    "PCM — give the file itself (avdb stream FILE), or pipe raw samples "
                                    "(ffmpeg -i FILE -f s16le -ar 16000 -ac 1 -)")
            data = rest + data
            n = len(data) // 2 * 2
            data, rest = data[:n], data[n:]
            if not n:
                continue
            x = np.frombuffer(data, dtype="<i2").astype(np.float32) / 32768.0
            if self.origin is None:
                self.origin = time.perf_counter() - len(x) / RATE
            yield x


def _is_regular_file(stream) -> bool:
    """Standard input redirected from a file (not a pipe, a terminal or a socket)."""
    import os
    import stat

    try:
        return stat.S_ISREG(os.fstat(stream.fileno()).st_mode)
    except (AttributeError, OSError, ValueError):      # (a BytesIO in tests, a closed stream)
        return False


class MicSource:
    """The default (or a named) input device through ``sounddevice`` at 16 kHz mono, until Ctrl-C."""

    def __init__(self, device: str | None = None, *, chunk_s: float = 0.02):
        try:
            import sounddevice  # noqa: F401
        except ImportError:
            raise AvdbError("microphone input needs sounddevice — pip install 'avdb[mic]', or stream a WAV "
                            "or standard input (-)") from None
        except OSError as exc:          # sounddevice is there, the PortAudio library is not
            raise AvdbError(f"microphone input needs the PortAudio library ({exc}) — install it (Debian/Ubuntu: "
                            "apt-get install libportaudio2), or stream a WAV or standard input (-)") from None
        self.device = int(device) if device and device.isdigit() else (device or None)
        self.name = f"microphone {device or '(default)'}"
        self.block = max(1, int(round(chunk_s * RATE)))
        self.paced = True
        self.origin: float | None = None
        self.duration_s = None

    def chunks(self) -> Iterator[np.ndarray]:
        """Chunks as the device delivers them, until Ctrl-C or SIGTERM: a stop is only noted, and the
        stream ends between chunks (never inside the synthesis of one), as at the end of a file."""
        import sounddevice as sd

        q: queue.Queue = queue.Queue()
        stop = threading.Event()

        def heard(indata, frames, when, status):           # PortAudio's thread
            q.put(indata[:, 0].copy())

        try:
            with stopped_by_signals(stop), sd.InputStream(samplerate=RATE, channels=1, dtype="float32",
                                                          blocksize=self.block, device=self.device, callback=heard):
                while not stop.is_set():
                    try:
                        x = q.get(timeout=0.05)
                    except queue.Empty:
                        continue
                    if self.origin is None:
                        self.origin = time.perf_counter() - len(x) / RATE
                    yield x
        except sd.PortAudioError as exc:
            raise AvdbError(f"{self.name}: cannot record ({exc}) — check the device (python -m sounddevice lists them)") \
                from None
        except KeyboardInterrupt:       # (off the main thread no handler is set: Ctrl-C still ends it)
            return


@contextlib.contextmanager
def stopped_by_signals(stop: threading.Event):
    """Ctrl-C (SIGINT) and SIGTERM set ``stop`` instead of interrupting, within the block (the main
    thread only; elsewhere they act as usual); the previous handlers are back afterwards."""
    import signal

    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda signum, frame: stop.set())
    except ValueError:                  # not the main thread
        pass
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def open_source(spec: str, *, chunk_s: float = 0.02, pace: bool = True):
    """``INPUT`` → a source: ``-`` standard input, ``mic`` / ``mic:DEVICE`` a microphone, else a WAV."""
    if spec == "-":
        return PcmSource(chunk_s=chunk_s)
    if (spec == "mic" or spec.startswith("mic:")) and not Path(spec).exists():
        return MicSource(spec[4:] or None, chunk_s=chunk_s)
    p = Path(spec)
    if not p.exists():
        raise AvdbError(f"{spec}: no such file (give a WAV, - for 16 kHz s16le PCM on standard input, or mic)")
    return WavSource(p, chunk_s=chunk_s, pace=pace)
