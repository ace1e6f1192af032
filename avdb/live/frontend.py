"""Incremental phone decoding behind one small interface (:class:`PhoneFrontEnd`).

A front end hears the stream's audio (and its MFCC frames, :class:`avdb.live.features.OnlineMfcc`)
and says, at any moment, what it believes was said so far: phone segments in time order, the last
one still open at its ``frontier_s``. Its belief about the recent past may change; the engine
decides (and never changes) what is older than its look-ahead.

Front ends:
- :class:`LabelFrontEnd` — given phone labels, revealed as the audio reaches them (true labels:
  the ceiling, and the exact-equivalence test with ``avdb synth --labels``);
- :class:`avdb.live.corpus_frontend.CorpusFrontEnd` — the store's own phone HMMs
  (``avdb train-aligner``), free phone recognition by a frame-synchronous Viterbi;
- :class:`avdb.live.generic_frontend.GenericFrontEnd` — pocketsphinx's en-us phone decoder
  (any English voice), through its streaming API;
- :class:`AutoFrontEnd` — both, until the store's speaker model has heard enough to choose.
:func:`make_front_end` builds the one ``--aligner`` asks for.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

Segment = tuple[str, float, float]       # (normalised phone, start s, end s)


class PhoneFrontEnd(Protocol):
    @property
    def name(self) -> str:
        """"labels" | "corpus" | "generic" (auto: the one it chose)."""

    def accept(self, samples: np.ndarray, mfcc) -> None:
        """New audio (16 kHz mono float32) — its MFCC frames are already in ``mfcc``."""

    def finish(self, mfcc) -> None:
        """The stream has ended (``mfcc`` is finished too)."""

    @property
    def frontier_s(self) -> float:
        """The audio time the current hypothesis reaches."""

    def segments(self, since_s: float) -> list[Segment]:
        """The current hypothesis from the segment holding ``since_s`` on, ending at ``frontier_s``."""

    def release(self, before_s: float) -> None:
        """Nothing before ``before_s`` will be asked for again (history may be dropped)."""

    def close(self) -> None:
        """The stream is over: give back what it holds (a pocketsphinx decoder)."""


class LabelFrontEnd:
    """Known phone intervals, revealed as the audio reaches them (a phone is known from its start)."""

    name = "labels"

    def __init__(self, phones: list[Segment]):
        self.phones = [(str(p), float(a), float(b)) for p, a, b in phones]
        self._audio = 0.0
        self._ended = False

    def accept(self, samples: np.ndarray, mfcc) -> None:
        self._audio = mfcc.audio_s

    def finish(self, mfcc) -> None:
        self._audio, self._ended = mfcc.audio_s, True

    @property
    def frontier_s(self) -> float:
        return self._audio

    def segments(self, since_s: float) -> list[Segment]:
        out = [(p, a, b if self._ended else min(b, self._audio)) for p, a, b in self.phones
               if b > since_s and a < self._audio]
        return [s for s in out if s[2] > s[1]]

    def release(self, before_s: float) -> None:
        return None

    def close(self) -> None:
        return None


class AutoFrontEnd:
    """``--aligner auto`` while the audio arrives: the corpus and the generic front end both hear
    it until ``decide_s`` of audio is in; meanwhile the hypothesis is that of the one the store's
    speaker model (:func:`avdb.align.speaker.identify`, on the stream's mean-subtracted MFCCs so far)
    leans to; at ``decide_s`` the choice is final and the other front end stops. ``reason`` says why."""

    def __init__(self, corpus, generic, speakers, *, decide_s: float = 1.0, every_s: float = 0.1):
        self.fronts = {"corpus": corpus, "generic": generic}
        self.speakers, self.decide_s, self.every_s = speakers, float(decide_s), float(every_s)
        self.choice, self.decided = "corpus", False
        self.reason = "auto: not decided yet"
        self._asked = -np.inf

    @property
    def name(self) -> str:
        return self.choice

    def _lean(self, mfcc, *, final: bool = False) -> None:
        from avdb.align.speaker import identify

        if self.decided or mfcc.n_frames < 10:
            return
        if not final and mfcc.audio_s < self._asked + self.every_s and mfcc.audio_s < self.decide_s:
            return
        self._asked = mfcc.audio_s
        who = identify(self.speakers, mfcc.cms())
        self.choice = "corpus" if who.speaker is not None else "generic"
        self.reason = f"auto: {who.reason} (first {mfcc.audio_s:.1f} s)"
        if final or mfcc.audio_s >= self.decide_s:
            self.decided = True
            other = self.fronts.pop("generic" if self.choice == "corpus" else "corpus")
            other.close()                    # its hypothesis is never asked for again: not decoded to the end

    def accept(self, samples: np.ndarray, mfcc) -> None:
        for f in self.fronts.values():
            f.accept(samples, mfcc)
        self._lean(mfcc)

    def finish(self, mfcc) -> None:
        self._lean(mfcc, final=True)
        self.fronts[self.choice].finish(mfcc)

    @property
    def frontier_s(self) -> float:
        return self.fronts[self.choice].frontier_s

    def segments(self, since_s: float) -> list[Segment]:
        return self.fronts[self.choice].segments(since_s)

    def release(self, before_s: float) -> None:
        for f in self.fronts.values():
            f.release(before_s)

    def close(self) -> None:
        for f in self.fronts.values():
            f.close()
        self.fronts = {self.choice: self.fronts[self.choice]} if self.choice in self.fronts else {}


def make_front_end(kind: str, *, hmm=None, label_phones: list[Segment] | None = None, cfg=None,
                   decoders=None, speakers=None, decide_s: float = 1.0) -> PhoneFrontEnd:
    """The front end ``kind`` (labels | corpus | generic | auto); ``hmm`` is the store's aligner for
    corpus, ``decoders`` a :class:`avdb.live.generic_frontend.DecoderPool` for generic (else a new
    decoder), ``speakers`` the store's speaker model for auto (see :class:`AutoFrontEnd`)."""
    if kind == "auto":
        return AutoFrontEnd(make_front_end("corpus", hmm=hmm, cfg=cfg), make_front_end("generic", decoders=decoders),
                            speakers, decide_s=decide_s)
    if kind == "labels":
        return LabelFrontEnd(label_phones or [])
    if kind == "corpus":
        from avdb.live.corpus_frontend import CorpusFrontEnd

        return CorpusFrontEnd(hmm, cfg=cfg)
    if kind == "generic":
        from avdb.live.generic_frontend import GenericFrontEnd

        return GenericFrontEnd(pool=decoders)
    raise ValueError(f"unknown front end {kind!r}")
