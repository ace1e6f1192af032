"""Training, storing and using the aligner against a store (the I/O edge of ``avdb.align``)."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avdb.align.coverage import text_coverage
from avdb.align.decode import viterbi_graph
from avdb.align.graphs import HOP_S, fill_words, force_align, loop_graph, segments, text_graph  # noqa: F401
from avdb.align.lexicon import cmu_dict, words_of
from avdb.align.model import PhoneHMM, features, train_hmm
from avdb.config import AlignerConfig, SelfLabelConfig
from avdb.corpus.labels import Interval
from avdb.corpus.phones import normalise_phone
from avdb.errors import AvdbError, StoreError
from avdb.store import aligner_io, labels_io
from avdb.store.db import Store
from avdb.store.frames_io import mfcc_by_take, phones_by_take


def take_features(conn, where: str | None = None, params=(), *, split: str | None = None) -> dict[int, np.ndarray]:
    """take id → aligner features [T, 48] (MFCC + Δ + ΔΔ) of the takes of ``split`` (or matching
    ``where``; see :func:`avdb.store.frames_io.takes_where`)."""
    return {k: features(mat) for k, (_, mat) in mfcc_by_take(conn, where, params, split=split).items()}


def frame_span(a: float, b: float, T: int) -> tuple[int, int]:
    return min(T - 1, int(round(a / HOP_S))), min(T, max(int(round(b / HOP_S)), int(round(a / HOP_S)) + 1))


def train_aligner(store: Store, *, name: str = "default", cfg: AlignerConfig = AlignerConfig(),
                  progress=None) -> dict:
    """``avdb train-aligner``: HMMs from the training split's own labels, stored in the store."""
    with store.connect() as conn:
        feats = take_features(conn, split="train")
        labels = phones_by_take(conn, split="train")
    if not feats:
        raise StoreError("no training takes — run `avdb split` first")
    utts = []
    for k, x in feats.items():
        ph = labels.get(k, [])
        if ph and len(x) >= 3 * len(ph):
            utts.append((x, [p for p, _, _ in ph], [frame_span(a, b, len(x)) for _, a, b in ph]))
    hmm = train_hmm(utts, cfg=cfg, progress=progress)
    with store.begin() as conn:
        aligner_io.put_aligner(conn, name, config_json=json.dumps(hmm.config), summary_json=json.dumps(hmm.summary),
                               model=hmm.to_bytes())
    return {"name": name, **hmm.summary}


def load_aligner(conn, name: str = "default") -> PhoneHMM:
    blob = aligner_io.aligner_blob(conn, name)
    if blob is None:
        raise StoreError(f"no aligner {name!r} in the store — run `avdb train-aligner` first")
    return PhoneHMM.from_bytes(blob)


def pronunciations(conn) -> dict[str, list[str]]:
    """Word → phones from the corpus's own word and phone tiers (most frequent pronunciation)."""
    words = labels_io.words(conn)
    ph = phones_by_take(conn)
    seen: dict[str, Counter] = {}
    for k, w, a, b in zip(words["take_id"], words["label"], words["start_s"], words["end_s"]):
        seq = tuple(p for p, pa, pb in ph.get(int(k), []) if pa >= a - 1e-4 and pb <= b + 1e-4 and p != "sil")
        if seq:
            seen.setdefault(str(w).lower(), Counter())[seq] += 1
    return {w: list(c.most_common(1)[0][0]) for w, c in seen.items()}


def lexicon_lookup(words: list[str], corpus: dict[str, list[str]], *, lexicon=None) -> list[list[str]]:
    """Phones of each word: the user's ``lexicon`` (an :class:`avdb.align.lexicon.Lexicon`, its first
    pronunciation) first, then the corpus's own pronunciation, then the CMU dictionary."""
    user = {w: [normalise_phone(p) for p in lexicon.entries[w][0]]
            for w in words if lexicon is not None and lexicon.entries.get(w)}
    missing = [w for w in words if w not in user and w not in corpus]
    cmu = {}
    if missing:
        d = cmu_dict()
        cmu = {w: [normalise_phone(p) for p in d[w][0]] for w in missing if w in d}
    oov = [w for w in words if w not in user and w not in corpus and w not in cmu]
    if oov:
        raise AvdbError(f"words not in the corpus or the CMU dictionary: {', '.join(sorted(set(oov)))} — "
                        "add them with --lexicon FILE (one line per word: 'WORD PH1 PH2 …', ARPAbet phones), "
                        "or respell them")
    return [user.get(w) or corpus.get(w) or cmu[w] for w in words]


@dataclass(frozen=True)
class LabelResult:
    """Labels of one recording. Unpacks as ``phones, words, mode`` (the older 3-tuple)."""

    phones: list[Interval]
    words: list[Interval]
    mode: str                          # aligned | recognized
    warnings: tuple[str, ...] = ()
    unexplained: str | None = None     # the text plainly does not cover the speech: what it leaves out

    def __iter__(self):
        return iter((self.phones, self.words, self.mode))


def align_features(hmm: PhoneHMM, feats: np.ndarray, duration_s: float, *, text: str | None, corpus_prons,
                   cfg: AlignerConfig = AlignerConfig(), where: str = "",
                   check_coverage: bool = True, lexicon=None) -> LabelResult:
    """Forced alignment (``text``) or free recognition (None) → phone and word intervals, mode.

    A phone without a model is aligned with a modelled phone of its class (a warning says so);
    a text that plainly does not cover the speech gets a warning too (``check_coverage``)."""
    T = len(feats)
    if text is not None:
        words = words_of(text)
        if not words:
            raise AvdbError("--text holds no words")
        prons = lexicon_lookup(words, corpus_prons, lexicon=lexicon)
        try:
            fa = force_align(hmm, feats, duration_s, words, prons, optional_silence=cfg.optional_silence, where=where)
        except ValueError:
            raise AvdbError(f"{where + ': ' if where else ''}the text has too many phones for {duration_s:.2f} s "
                            "of audio — check the text") from None
        warns, unexplained = [], None
        if fa.backoff:
            warns.append("no model for " + ", ".join(f"{p!r} (aligned as {q!r})" for p, q in sorted(fa.backoff.items())))
        if check_coverage:
            cov = text_coverage(hmm, feats, fa.states)
            if cov.share > SelfLabelConfig().coverage_refuse:
                unexplained = f"{cov.describe()} — is the text complete?"
                warns.append(unexplained)
        return LabelResult(fa.phones, fa.words, "aligned", tuple(warns), unexplained)
    a = viterbi_graph(hmm.emissions(feats), loop_graph(hmm, cfg.lm_weight, cfg.insertion_penalty))
    return LabelResult(segments(a, hmm.phones, duration_s, T), [], "recognized")


def align_audio(store: Store, audio: str | Path, *, text: str | None = None, name: str = "default"):
    """Labels for a new recording: (phones, words, mode)."""
    from avdb.corpus.audio import read_wav
    from avdb.featurize.mfcc import take_mfcc

    wav = read_wav(audio)
    feats = features(take_mfcc(wav.samples)[1])
    with store.connect() as conn:
        hmm = load_aligner(conn, name)
        prons = pronunciations(conn) if text is not None else {}
    return align_features(hmm, feats, wav.duration_s, text=text, corpus_prons=prons, where=str(audio))
