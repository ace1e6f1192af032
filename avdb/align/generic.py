"""The generic English front end: labels for any English voice, from pocketsphinx (DESIGN.md §13).

The corpus aligner (``align/service.py``) knows the store's own speakers; this one knows none and
serves every other voice. pocketsphinx's wheel ships the en-us acoustic model (continuous 3-state
phone HMMs), the CMU dictionary and the word language model, so nothing is downloaded.

Stages of :func:`align_text`:
1. words: the text, lower-cased and stripped of punctuation like ``align/lexicon.py``; each word's
   pronunciations from the user's lexicon (``--lexicon FILE``, ``WORD PH1 PH2 …``), else
   pocketsphinx's dictionary, else the CMU dictionary package; words in none are ONE error;
2. word pass: pocketsphinx's forced alignment of the words (optional pauses between them);
3. phone pass: pocketsphinx's second, state-level pass inside the words found. When it fails
   (it does on some fast speech) the phones are split within each aligned word in proportion to
   their typical durations, and ``notes`` says so;
4. pocketsphinx's phones → avdb's (ARPAbet without stress; ``SIL`` and the fillers → ``sil``),
   intervals covering the whole audio;
5. the confidence of the result (``align/confidence.py``).

:func:`recognize` decodes the words with pocketsphinx's language model first, then aligns them.
pocketsphinx is imported lazily (``avdb --help`` stays fast) and its decoders are built once per
process and kept.
"""

from __future__ import annotations

import functools
import math
import re
import time
import unicodedata
import warnings
import zlib
from dataclasses import dataclass, field

import numpy as np

from avdb.align.confidence import Confidence, confidence, word_agreement
from avdb.align.lexicon import Lexicon, words_of
from avdb.config import GenericConfig
from avdb.corpus.labels import Interval
from avdb.corpus.phones import is_vowel, normalise_phone
from avdb.errors import InputError

RATE = 16000
FRAME_S = 0.01                      # pocketsphinx's frame rate is 100 per second
# pocketsphinx's acoustic scores are logs to base 1.0001, shifted right by SENSCR_SHIFT = 10 bits
NATS_PER_SCORE = 1024 * math.log(1.0001)
_ALT = re.compile(r"\(\d+\)$")
_ALIAS = "__lx"                     # words added from a lexicon: "<word>__lx<crc>" (see _add_word)
FILLERS = frozenset({"<s>", "</s>", "<sil>", "(null)", "[noise]", "[speech]"})
# relative durations for the split fall-back (typical phone durations of read English, ~ms/10)
_SPLIT_WEIGHT = {"vowel": 1.0, "stop": 0.7, "fricative": 0.9, "other": 0.7}
_STOPS = frozenset({"p", "b", "t", "d", "k", "g", "ch", "jh"})
_FRICATIVES = frozenset({"f", "v", "th", "dh", "s", "z", "sh", "zh", "hh"})


def avdb_phone(ps_phone: str) -> str:
    """avdb's phone for a pocketsphinx phone: ARPAbet lower case; ``SIL`` and fillers (``+NSN+``,
    ``+SPN+`` …) are ``sil``."""
    p = ps_phone.strip()
    return "sil" if not p or p.upper() == "SIL" or p.startswith("+") else normalise_phone(p)


def base_word(token: str) -> str:
    """The word of a pocketsphinx token: alternative (``began(2)``) and lexicon alias dropped."""
    w = _ALT.sub("", token)
    return w.split(_ALIAS, 1)[0]


def text_words(text: str) -> list[str]:
    """Words of a text as ``align/lexicon.py`` reads them (NFC, lower case, punctuation stripped)."""
    return words_of(unicodedata.normalize("NFC", text))


@dataclass(frozen=True)
class GenericLabels:
    """Labels of one utterance from the generic front end.

    ``phones`` cover the whole audio, in order, without gaps (pauses are ``sil``); ``words`` are
    the spoken words only. ``text`` is what was aligned (the normalised words of the given text,
    or the recognized words); ``recognized`` is set by :func:`recognize` only. ``timing`` holds
    seconds per stage (``load``, ``recognize``, ``words``, ``phones``, ``total``); ``notes`` say
    what the front end had to do (a fall-back, a word from the lexicon); ``phone_pass`` is
    ``"pocketsphinx"`` (its phone pass), ``"split"`` (phones split within words) or ``"none"``
    (nothing aligned)."""

    phones: list[tuple[str, float, float]]
    words: list[tuple[str, float, float]]
    text: str
    duration_s: float
    confidence: Confidence
    recognized: str | None = None
    phone_pass: str = "pocketsphinx"
    timing: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def phone_intervals(self) -> list[Interval]:
        return [Interval(a, b, p) for p, a, b in self.phones]

    def word_intervals(self) -> list[Interval]:
        return [Interval(a, b, w) for w, a, b in self.words]

    def to_dict(self) -> dict:
        return {"front_end": "generic", "text": self.text, "recognized": self.recognized,
                "phone_pass": self.phone_pass, "phones": len(self.phones), "words": len(self.words),
                "confidence": self.confidence.to_dict(), "notes": list(self.notes),
                "timing": {k: round(v, 4) for k, v in self.timing.items()}}


# ---- pocketsphinx decoders (built once per process) ----------------------------------------------

@functools.lru_cache(maxsize=4)
def _aligner(beam: float, word_beam: float, silence_prob: float):
    from pocketsphinx import Decoder

    # bestpath off: with it, alignment can end in a fake one-frame </s> and the phone pass fails
    return Decoder(lm=None, loglevel="FATAL", bestpath=False, beam=beam, pbeam=beam, wbeam=word_beam,
                   lpbeam=word_beam, lponlybeam=word_beam, silprob=silence_prob)


@functools.lru_cache(maxsize=1)
def _recognizer():
    from pocketsphinx import Decoder

    return Decoder(loglevel="FATAL")


def aligner(cfg: GenericConfig = GenericConfig()):
    """The pocketsphinx decoder that aligns texts under ``cfg`` (built on first use, ≈ 0.3 s)."""
    return _aligner(cfg.beam, cfg.word_beam, cfg.silence_prob)


def _pcm(samples: np.ndarray) -> bytes:
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    return (np.clip(np.nan_to_num(x), -1.0, 1.0) * 32767).astype("<i2").tobytes()


def _run(decoder, pcm: bytes) -> bool:
    """One pass over the whole utterance; False when pocketsphinx gives up."""
    try:
        with warnings.catch_warnings():   # "deprecated and unnecessary", says pocketsphinx 5.1; it is not:
            warnings.simplefilter("ignore", DeprecationWarning)   # without it a decoder's first utterance
            decoder.start_stream()        # differs from its later ones (noise statistics carried over)
        decoder.start_utt()
        decoder.process_raw(pcm, full_utt=True)
        decoder.end_utt()
    except RuntimeError:
        return False
    return True


# ---- pronunciations ------------------------------------------------------------------------------

def _as_lexicon(lexicon) -> Lexicon:
    if lexicon is None:
        return Lexicon()
    if isinstance(lexicon, Lexicon):
        return lexicon
    return Lexicon({str(k).lower(): [list(p) for p in v] for k, v in dict(lexicon).items()})


def _add_word(decoder, word: str, prons: list[list[str]]) -> str:
    """Add ``word``'s pronunciations to the decoder under an alias unique to them (the decoder is
    shared by every call of the process: a lexicon never changes another call's dictionary)."""
    phones = [[avdb_phone(p).upper() for p in pron] for pron in prons]
    alias = f"{word}{_ALIAS}{zlib.crc32(repr(phones).encode()):08x}"
    if decoder.lookup_word(alias) is None:
        for k, ph in enumerate(phones):
            decoder.add_word(alias if k == 0 else f"{alias}({k + 1})", " ".join(ph), k == len(phones) - 1)
    return alias


def pronounce(decoder, words: list[str], lexicon=None, *, source: str = "--text") -> tuple[list[str], list[str]]:
    """(the decoder's token for each word, notes): the lexicon's pronunciations first, then
    pocketsphinx's dictionary, then the CMU dictionary package. Words found in none are one
    :class:`InputError` that names them all and says how to add them."""
    lex = _as_lexicon(lexicon)
    tokens, missing, notes = [], [], []
    for w in words:
        if w in lex.entries:
            tokens.append(_add_word(decoder, w, lex.entries[w]))
            notes.append(f"{w!r} from {lex.path or 'the lexicon'}")
        elif decoder.lookup_word(w) is not None:
            tokens.append(w)
        else:
            prons = lex.lookup(w)          # the CMU dictionary package (newer than pocketsphinx's copy)
            if prons:
                tokens.append(_add_word(decoder, w, prons))
            else:
                missing.append(w)
                tokens.append(w)
    if missing:
        listed = ", ".join(repr(w) for w in dict.fromkeys(missing))
        n = len(dict.fromkeys(missing))
        raise InputError(source, f"{n} word{'s are' if n > 1 else ' is'} not in the generic front end's "
                         f"dictionary: {listed}",
                         fix=f"add {'them' if n > 1 else 'it'} with --lexicon FILE (one line per word: 'WORD PH1 "
                             f"PH2 …', ARPAbet phones), or respell {'them' if n > 1 else 'it'}")
    return tokens, list(dict.fromkeys(notes))


# ---- the passes -------------------------------------------------------------------------------------

def _word_pass(decoder, pcm: bytes, tokens: list[str]) -> list[tuple[str, int, int]] | None:
    """Segments (token, first frame, end frame exclusive), fillers included; None when it fails."""
    try:
        decoder.set_align_text(" ".join(tokens))
    except RuntimeError:
        return None
    if not _run(decoder, pcm) or decoder.hyp() is None:
        return None
    return [(s.word, s.start_frame, s.end_frame + 1) for s in (decoder.seg() or [])]


def _phone_pass(decoder, pcm: bytes):
    """[(ps phone, first frame, end frame exclusive, score)] from pocketsphinx's state-level
    second pass over the word pass just run; None when it fails."""
    try:
        decoder.set_alignment()
    except RuntimeError:
        return None
    if not _run(decoder, pcm):
        return None
    al = decoder.get_alignment()
    if al is None:
        return None
    return [(p.name, p.start, p.start + p.duration, p.score) for p in al.phones()]


def _split_weight(phone: str) -> float:
    if is_vowel(phone):
        return _SPLIT_WEIGHT["vowel"]
    if phone in _STOPS:
        return _SPLIT_WEIGHT["stop"]
    return _SPLIT_WEIGHT["fricative" if phone in _FRICATIVES else "other"]


def split_word(phones: list[str], start: float, end: float) -> list[tuple[str, float, float]]:
    """Phones of one word over [start, end] (s), in proportion to their typical durations."""
    w = np.array([_split_weight(p) for p in phones], float)
    edges = start + (end - start) * np.concatenate([[0.0], np.cumsum(w) / w.sum()])
    return [(p, float(a), float(b)) for p, a, b in zip(phones, edges[:-1], edges[1:])]


def _cover(phones: list[tuple[str, float, float]], duration_s: float) -> list[tuple[str, float, float]]:
    """Intervals in order covering [0, duration]: gaps become ``sil``, neighbouring ``sil`` merge,
    nothing runs past the end."""
    out: list[tuple[str, float, float]] = []
    t = 0.0
    for p, a, b in sorted(phones, key=lambda q: q[1]):
        a, b = max(a, t), min(b, duration_s)
        if b <= a + 1e-9:
            continue
        if a > t + 1e-9:
            out.append(("sil", t, a))
        out.append((p, a, b))
        t = b
    if t < duration_s - 1e-9:
        out.append(("sil", t, duration_s))
    merged: list[tuple[str, float, float]] = []
    for p, a, b in out:
        if merged and p == "sil" and merged[-1][0] == "sil":
            merged[-1] = ("sil", merged[-1][1], b)
        else:
            merged.append((p, a, b))
    return merged or [("sil", 0.0, duration_s)]


def _check_audio(samples_16k, source: str) -> np.ndarray:
    x = np.asarray(samples_16k)
    if x.ndim != 1 or x.size == 0:
        raise InputError(source, f"audio samples have shape {x.shape}; expected a non-empty mono signal (n,)",
                         fix="pass 16 kHz mono samples")
    return x.astype(np.float32, copy=False)


def align_text(samples_16k: np.ndarray, text: str, *, lexicon=None, cfg: GenericConfig = GenericConfig(),
               source: str = "--text") -> GenericLabels:
    """Forced alignment of ``text`` on ``samples_16k`` [shape=(n,)] (16 kHz mono, float in [-1, 1]):
    words, then phones (see the module docstring).

    ``lexicon`` (a :class:`Lexicon` from ``read_lexicon``, or ``{word: [[PH, …], …]}``) gives
    pronunciations for words the dictionary lacks (and replaces its own). ``source`` names the
    text's origin in errors. Raises :class:`InputError` for a text without words or with words
    found nowhere; anything else the aligner cannot do shows in ``confidence``."""
    t0 = time.perf_counter()
    x = _check_audio(samples_16k, source)
    words = text_words(text)
    if not words:
        raise InputError(source, "the text holds no words", fix="give the words spoken, or no text for recognition")
    decoder = aligner(cfg)
    t_load = time.perf_counter() - t0
    tokens, notes = pronounce(decoder, words, lexicon, source=source)
    labels = _align_tokens(decoder, x, tokens, cfg=cfg, notes=notes)
    labels.timing.update(load=t_load, total=time.perf_counter() - t0)
    return labels


def _align_tokens(decoder, x: np.ndarray, tokens: list[str], *, cfg: GenericConfig, notes: list[str],
                  agreement: float | None = None, recognized: str | None = None) -> GenericLabels:
    duration = len(x) / RATE
    pcm = _pcm(x)
    words = [base_word(t) for t in tokens]
    t0 = time.perf_counter()
    segs = _word_pass(decoder, pcm, tokens)
    t1 = time.perf_counter()
    timing = {"words": t1 - t0, "phones": 0.0}
    spoken = [(tok, a, b) for tok, a, b in (segs or []) if tok.lower() not in FILLERS]
    reached_end = segs is not None and [base_word(t) for t, _, _ in spoken] == words
    if segs is None:
        notes = [*notes, "pocketsphinx found no alignment of the text"]
    elif not reached_end:
        notes = [*notes, f"the alignment stopped after {len(spoken)} of {len(words)} words"]
    phones, fit, how = _phones(decoder, pcm, segs, spoken, cfg, notes)
    timing["phones"] = time.perf_counter() - t1
    phones = _cover(phones, duration)
    if how == "split" and segs is not None:
        notes = [*notes, "pocketsphinx's phone pass failed (fast speech?): phones split within each aligned word "
                 "in proportion to their typical durations"]
    conf = confidence(phones=phones, samples=x, reached_end=reached_end, fit=fit, agreement=agreement, cfg=cfg)
    return GenericLabels(phones=phones, words=[(base_word(t), a * FRAME_S, min(b * FRAME_S, duration))
                                               for t, a, b in spoken],
                         text=" ".join(words), duration_s=duration, confidence=conf, recognized=recognized,
                         phone_pass=how, timing=timing, notes=tuple(notes))


def _phones(decoder, pcm, segs, spoken, cfg: GenericConfig, notes):
    """(phones [(avdb phone, start_s, end_s)], fit in nats per speech frame or None, how)."""
    if segs is None:
        return [], None, "none"
    ph = _phone_pass(decoder, pcm) if cfg.phone_pass else None
    if ph:
        speech = [(p, a, b, s) for p, a, b, s in ph if avdb_phone(p) != "sil"]
        frames = sum(b - a for _, a, b, _ in speech)
        fit = NATS_PER_SCORE * sum(s for *_, s in speech) / frames if frames else None
        return [(avdb_phone(p), a * FRAME_S, b * FRAME_S) for p, a, b, _ in ph], fit, "pocketsphinx"
    out = []
    for tok, a, b in spoken:
        pron = decoder.lookup_word(tok) or ""
        out += split_word([avdb_phone(p) for p in pron.split()], a * FRAME_S, b * FRAME_S)
    return out, None, "split"


def recognize(samples_16k: np.ndarray, *, text: str | None = None, cfg: GenericConfig = GenericConfig(),
              source: str = "audio") -> GenericLabels:
    """Recognition without a text: pocketsphinx decodes the words with its language model, then
    they are aligned as by :func:`align_text`. ``recognized`` holds the words found. With
    ``text`` (a transcript to check against), ``confidence.agreement`` is 1 − the word error rate
    of the recognized words against it."""
    t0 = time.perf_counter()
    x = _check_audio(samples_16k, source)
    rec = _recognizer()
    t_load = time.perf_counter() - t0
    t1 = time.perf_counter()
    found = []
    if _run(rec, _pcm(x)) and rec.hyp() is not None:
        found = [base_word(s.word) for s in (rec.seg() or []) if s.word.lower() not in FILLERS]
    t_rec = time.perf_counter() - t1
    recognized = " ".join(found)
    agreement = word_agreement(recognized.split(), text_words(text)) if text is not None else None
    decoder = aligner(cfg)
    if found:
        labels = _align_tokens(decoder, x, found, cfg=cfg, notes=[], agreement=agreement, recognized=recognized)
    else:
        phones = [("sil", 0.0, len(x) / RATE)]
        conf = confidence(phones=phones, samples=x, reached_end=True, agreement=agreement, cfg=cfg)
        labels = GenericLabels(phones=phones, words=[], text="", duration_s=len(x) / RATE, confidence=conf,
                               recognized="", phone_pass="none", timing={"words": 0.0, "phones": 0.0},
                               notes=("no words recognized",))
    labels.timing.update(load=t_load + labels.timing.get("load", 0.0), recognize=t_rec,
                         total=time.perf_counter() - t0)
    return labels

