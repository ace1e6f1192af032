"""What every stream of one store shares, built once: the warm selector, the ARKit calibration,
the MFCC bases, the corpus aligner (when trained) and the memo of pre-filtered candidates.

:func:`load_live_model` reads the store once; :meth:`LiveModel.stream` then starts a stream's
:class:`avdb.live.engine.OnlineSynthesizer` with the front end ``--aligner`` asks for. The model is
read-only after it is built except for the candidate memo, so streams served by one thread share
it freely.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from avdb.config import LiveConfig, SelectConfig
from avdb.errors import AvdbError, StoreError

if TYPE_CHECKING:
    from avdb.live.engine import CandidateMemo
    from avdb.select.selector import Selector

ALIGNERS = ("auto", "corpus", "generic")
MEMO_VERSION = 1          # bump when the candidate memo's arrays change meaning


@dataclass
class LiveModel:
    selector: Selector                # warm
    calibration: dict                 # the store's ARKit calibration
    basis: object                     # avdb.featurize.mfcc.AnalysisBasis
    select_cfg: SelectConfig
    hmm: object | None = None         # the store's corpus aligner (PhoneHMM), if trained
    prior_mean: np.ndarray | None = None   # [16] mean raw cepstrum of training audio (running CMS start)
    candidates: CandidateMemo | None = None   # the pre-filter memo shared by the streams (made on first use)
    speakers: tuple[str, ...] = ()
    decoders: Any = None             # avdb.live.generic_frontend.DecoderPool (pocketsphinx decoders to reuse)
    speakers_model: object = None    # the store's speaker model (avdb.align.speaker), for --aligner auto
    store_path: str | None = None    # where the candidate memo is kept between processes
    n_codes: int = 0                 # the selector's vocabulary size as built (codes a memo key may hold)
    _remembered: int = 0

    def warm_up(self, kinds: tuple[str, ...] | None = None) -> None:
        """Stream half a second of quiet noise through each front end once, so that a session's first
        chunk does not pay for imports, compiled kernels and the pocketsphinx model."""
        from avdb.live.engine import CandidateMemo
        from avdb.live.generic_frontend import DecoderPool

        if self.decoders is None:
            self.decoders = DecoderPool()
        if self.candidates is None:
            self.candidates = CandidateMemo()
        stored = self._memo_key()
        if stored is not None:
            from avdb.store.cache_io import load_arrays

            arrays = load_arrays(self.store_path, *stored)
            if arrays is not None:
                self.candidates.load(arrays)
        self.candidates.prefill(self.selector)
        self._remembered = len(self.candidates)
        kinds = kinds or (("auto",) if self.front_end_kind("auto") == "auto" else ("corpus", "generic")
                          if self.hmm is not None else ("generic",))
        x = (0.003 * np.random.default_rng(0).standard_normal(8000)).astype(np.float32)
        for kind in kinds:
            engine = self.stream(aligner=kind, cfg=LiveConfig(lookahead_ms=40.0))
            for a in range(0, len(x), 320):
                engine.feed(x[a:a + 320])
            engine.finish()
            engine.close()

    def stream(self, *, aligner: str = "auto", cfg: LiveConfig = LiveConfig(), labels=None):
        """A new stream's synthesizer. aligner : auto | corpus | generic; ``labels`` (phone
        intervals) replaces the front end with known labels."""
        from avdb.live.engine import CandidateMemo, OnlineSynthesizer
        from avdb.live.frontend import make_front_end

        if self.candidates is None:
            self.candidates = CandidateMemo()
        if labels is not None:
            front = make_front_end("labels", label_phones=labels)
        else:
            front = make_front_end(self.front_end_kind(aligner), hmm=self.hmm, decoders=self.decoders,
                                   speakers=self.speakers_model, decide_s=cfg.decide_s)
        return OnlineSynthesizer(self.selector, front, calibration=self.calibration, basis=self.basis, cfg=cfg,
                                 prior_mean=self.prior_mean, candidates=self.candidates)

    def _memo_key(self) -> tuple[str, str] | None:
        """(cache key, fingerprint) of the candidate memo beside the store (None: no store path)."""
        if not self.store_path:
            return None
        import json

        return ("live-candidates:" + json.dumps([MEMO_VERSION, self.select_cfg.prefilter, self.n_codes]),
                str(self.selector.units.state))

    def remember(self) -> None:
        """Keep the candidate memo beside the store (``<store>.cache/``) when streams have added to it:
        the next process starts with every context asked for so far (derived data, safe to delete)."""
        stored = self._memo_key()
        if stored is None or self.candidates is None or len(self.candidates) <= self._remembered:
            return
        from avdb.store.cache_io import save_arrays

        save_arrays(self.store_path, *stored, self.candidates.to_arrays(self.n_codes))
        self._remembered = len(self.candidates)

    def ready_for(self, aligner: str, sessions: int) -> str:
        """:meth:`front_end_kind` of ``aligner``, with a pocketsphinx decoder built for each of
        ``sessions`` when it needs them (a server does it before its first session: building one
        holds the interpreter for ≈ 0.2 s, which a running session would feel as latency)."""
        from avdb.live.generic_frontend import DecoderPool

        kind = self.front_end_kind(aligner)
        if kind in ("auto", "generic"):
            if self.decoders is None:
                self.decoders = DecoderPool()
            self.decoders.fill(sessions)
        return kind

    def front_end_kind(self, aligner: str) -> str:
        """corpus | generic | auto for ``--aligner``. ``auto`` is the generic front end when the
        store has no corpus aligner, the corpus one when it has no speaker model to tell voices
        apart, else both until the speaker model decides (:class:`avdb.live.frontend.AutoFrontEnd`)."""
        if aligner not in ALIGNERS:
            raise AvdbError(f"--aligner {aligner!r}: use one of {', '.join(ALIGNERS)}")
        if aligner == "corpus" and self.hmm is None:
            raise StoreError("--aligner corpus: the store has no trained aligner — run `avdb train-aligner` first, "
                             "or use --aligner generic")
        if aligner == "auto":
            return "generic" if self.hmm is None else "corpus" if self.speakers_model is None else "auto"
        return aligner

    def front_end_reason(self, aligner: str) -> str:
        """Why ``--aligner`` chose the front end :meth:`front_end_kind` names (as ``avdb synth`` says
        it; an ``auto`` that decides while it listens gives its own reason)."""
        if aligner != "auto":
            return f"--aligner {aligner}"
        if self.hmm is None:
            return "auto: the store has no corpus aligner"
        if self.speakers_model is None:
            return "auto: the store has no speaker model to tell other voices by"
        return "auto: not decided yet"


def load_live_model(store, *, method: str = "avdb", speaker: str | None = None, progress=None,
                    warm: bool = True) -> LiveModel:
    """The shared parts of streaming from ``store`` with ``method``'s configuration (the store's
    tuned one for ``avdb``, as ``avdb synth`` uses); ``warm``: run :meth:`LiveModel.warm_up`."""
    from avdb.calibration import calibration_of
    from avdb.live.guide import live_guide
    from avdb.select.methods import store_config
    from avdb.synthesis.synthesizer import Synthesizer

    cfg = store_config(store, method)
    synth = Synthesizer(store, cfg, speaker=speaker, progress=progress)
    sel = synth.selector(synth.scope())
    _ = sel.tier_index, sel.guide             # built now, not inside the first stream's first update
    live_guide(sel)                           # the same guide, at the cost of a few frames
    calibration = calibration_of(store)
    hmm = _aligner(store)
    model = LiveModel(sel, calibration, synth.basis, cfg, hmm, training_cepstrum(store, synth.basis),
                      speakers=tuple(synth.speakers), store_path=str(store.path), n_codes=len(sel.vocab))
    if hmm is not None:
        from avdb.synthesis.labelling import speaker_model

        model.speakers_model = speaker_model(store)
    if warm:
        model.warm_up()
    return model


def _aligner(store):
    from avdb.align.service import load_aligner

    try:
        with store.connect() as conn:
            return load_aligner(conn)
    except StoreError:
        return None


def training_cepstrum(store, basis, *, takes: int = 12) -> np.ndarray | None:
    """[16] the mean raw cepstrum (before mean subtraction) of a few training takes' audio, the
    prior a stream's running mean starts from (None when their audio is not at hand)."""
    from avdb.corpus.audio import read_wav
    from avdb.errors import InputError
    from avdb.featurize.mfcc import mfcc
    from avdb.store.live_io import training_audio

    with store.read() as duck:
        paths = training_audio(duck, takes)
    means = []
    for p in paths:
        try:
            means.append(mfcc(read_wav(p).samples, basis=basis)[1].mean(axis=0))
        except (InputError, OSError):
            continue
    return np.mean(means, axis=0) if means else None
