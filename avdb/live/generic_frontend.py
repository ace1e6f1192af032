"""The generic front end, incremental: pocketsphinx's en-us phone decoder (any English voice).

pocketsphinx's wheel ships the acoustic model and a phone language model (``en-us-phone.lm.bin``),
so nothing is downloaded. Its decoder runs in ``allphone`` mode through its streaming API:
:meth:`GenericFrontEnd.accept` hands it the new PCM (``process_raw``), and the partial hypothesis's
phone segmentation (``seg()``, 10 ms frames) is the current belief. pocketsphinx normalises the
cepstra with its own live mean, so it needs nothing but the samples. Phones become avdb's as the
offline generic front end maps them (:func:`avdb.align.generic.avdb_phone`: ARPAbet without
stress; ``SIL`` and the fillers ``+NSN+``, ``+SPN+`` … → ``sil``).
"""

from __future__ import annotations

import threading

import numpy as np

FRAME_S = 0.01               # pocketsphinx's frame rate is 100 per second
LANGUAGE_WEIGHT = 2.0        # phone LM weight (pocketsphinx allphone: higher = fewer, longer phones)


def phone_decoder():
    """A pocketsphinx decoder in allphone mode over the packaged en-us model (≈ 0.2 s to build)."""
    from pocketsphinx import Decoder, get_model_path

    model = get_model_path()
    return Decoder(hmm=f"{model}/en-us/en-us", allphone=f"{model}/en-us/en-us-phone.lm.bin", lm=None,
                   lw=LANGUAGE_WEIGHT, beam=1e-20, pbeam=1e-20, loglevel="FATAL")


def pcm16(samples: np.ndarray) -> bytes:
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    return (np.clip(np.nan_to_num(x), -1.0, 1.0) * 32767).astype("<i2").tobytes()


class DecoderPool:
    """pocketsphinx decoders kept for reuse (building one reads the model: ≈ 0.2 s); a stream takes
    one for its utterance and gives it back when it closes."""

    def __init__(self):
        self._free: list = []
        self._lock = threading.Lock()

    def take(self):
        with self._lock:
            if self._free:
                return self._free.pop()
        return phone_decoder()

    def give(self, decoder) -> None:
        with self._lock:
            self._free.append(decoder)


class GenericFrontEnd:
    """Streaming phone recognition by pocketsphinx (one decoder, one utterance per stream)."""

    name = "generic"

    def __init__(self, decoder=None, *, pool: DecoderPool | None = None):
        self.pool = pool
        self.decoder = decoder or (pool.take() if pool is not None else phone_decoder())
        self.decoder.start_utt()
        self.samples = 0
        self.ended = False
        self._segs: list[tuple[str, float, float]] = []
        self._stale = True

    def accept(self, samples: np.ndarray, mfcc) -> None:
        if len(samples):
            self.decoder.process_raw(pcm16(samples), False, False)
            self.samples += len(samples)
            self._stale = True

    def finish(self, mfcc) -> None:
        if not self.ended:
            self.decoder.end_utt()
            self.ended, self._stale = True, True

    @property
    def frontier_s(self) -> float:
        if self.ended:
            return self.samples / 16000
        segs = self._read()
        return segs[-1][2] if segs else 0.0

    def _read(self) -> list[tuple[str, float, float]]:
        from avdb.align.generic import avdb_phone

        if self._stale:
            out = []
            for s in self.decoder.seg() or []:
                a, b = s.start_frame * FRAME_S, (s.end_frame + 1) * FRAME_S
                if b > a:
                    out.append((avdb_phone(s.word), a, b))
            if self.ended and out:
                out[-1] = (out[-1][0], out[-1][1], max(out[-1][2], self.samples / 16000))
            self._segs, self._stale = _merge_silences(out), False
        return self._segs

    def segments(self, since_s: float) -> list[tuple[str, float, float]]:
        return [s for s in self._read() if s[2] > since_s]

    def release(self, before_s: float) -> None:
        return None

    def close(self) -> None:
        """End the utterance (if the stream did not) and give the decoder back to its pool."""
        if self.decoder is None:
            return
        if not self.ended:
            self.decoder.end_utt()
            self.ended = True
        if self.pool is not None:
            self.pool.give(self.decoder)
        self.decoder = None


def _merge_silences(segs: list[tuple[str, float, float]]) -> list[tuple[str, float, float]]:
    """Contiguous segments: gaps are closed by the earlier segment, neighbouring silences merge."""
    out: list[tuple[str, float, float]] = []
    for p, a, b in segs:
        if out:
            q, a0, _ = out[-1]
            if q == p == "sil":
                out[-1] = (q, a0, b)
                continue
            out[-1] = (q, a0, a)
        out.append((p, a, b))
    return [s for s in out if s[2] > s[1]]
