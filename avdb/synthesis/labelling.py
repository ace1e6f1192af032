"""Labels for a recording that came without a TextGrid: which front end labels it, and whether its
labels can be trusted (DESIGN.md §13, issue 23).

Two front ends:
- ``corpus``: the store's own phone HMMs (``avdb train-aligner``), speaker-dependent: they know the
  corpus's speakers, not other voices;
- ``generic``: pocketsphinx's speaker-independent en-us model (``avdb/align/generic.py``), for any
  English voice.

``--aligner auto`` (the default) takes the corpus aligner when the voice is one of the store's
speakers (the speaker model of ``avdb/align/speaker.py`` decides from the audio) and the generic
one otherwise, and says why. Every utterance's labels carry a confidence; labels below it are an
:class:`AvdbError` naming what looks wrong, unless ``force`` (then a warning).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from avdb.errors import AvdbError, StoreError

if TYPE_CHECKING:
    from avdb.align.lexicon import Lexicon
    from avdb.align.model import PhoneHMM
    from avdb.align.speaker import SpeakerModel
    from avdb.featurize.mfcc import AnalysisBasis

FRONT_ENDS = ("auto", "corpus", "generic")
SPEAKER_KEY = "speaker_model:v3"


@dataclass(frozen=True)
class Labelled:
    """The labels of one recording and how they were made."""

    phones: list                 # avdb.corpus.labels.Interval, covering the audio
    words: list
    mode: str                    # "labels" (a file) | "aligned" (a text) | "recognized"
    front_end: str               # "file" | "corpus" | "generic"
    reason: str                  # why that front end labelled it
    confidence: dict | None = None
    warnings: tuple[str, ...] = ()
    recognized: str | None = None  # the words recognition found

    def to_json(self) -> dict:
        return {"front_end": self.front_end, "mode": self.mode, "reason": self.reason,
                "confidence": self.confidence, "recognized": self.recognized}

    def describe(self) -> str:
        """One line for a command's text output."""
        how = {"aligned": "forced-aligned the text", "recognized": "recognized the speech"}.get(self.mode, "")
        conf = self.confidence or {}
        score = f", confidence {conf['score']:.2f}" if conf.get("score") is not None else ""
        heard = f" (heard: {self.recognized!r})" if self.recognized else ""
        return f"{how} with the {self.front_end} front end ({self.reason}{score}){heard}"


def file_labelling(labels, *, reason: str | None = None) -> dict:
    """The ``labelling`` entry of an output whose phones come from the TextGrid ``labels``."""
    return {"front_end": "file", "mode": "labels", "reason": reason or str(labels), "confidence": None,
            "recognized": None}


# what to give instead of labels a front end cannot vouch for, in each command's own terms:
# (the text of an input without one, its phone labels)
HINTS = {"synth": ("give what is said with --text", "give phone labels with --labels"),
         "batch": ("put what is said beside it as <stem>.txt (or in the manifest's text column)",
                   "put its phone labels beside it as <stem>.TextGrid"),
         "align": ("give what is said with --text", "label its phones in Praat")}


@dataclass
class FrontEnds:
    """What labelling needs, loaded once per command and shipped to batch workers (picklable).

    aligner : "auto" | "corpus" | "generic"; force : write labels below the confidence threshold
    (with a warning) instead of refusing them; lexicon : ``{word: [[PH, …], …]}`` for words the
    generic dictionary lacks (``--lexicon FILE``)."""

    choice: str = "auto"
    force: bool = False
    hmm: PhoneHMM | None = None              # the corpus aligner (None: none trained)
    prons: dict = field(default_factory=dict)
    speakers: SpeakerModel | None = None     # the store's speaker model (avdb.align.speaker)
    lexicon: Lexicon | None = None
    corpus_error: str | None = None          # why there is no corpus aligner
    basis: AnalysisBasis | None = None       # MFCC bases
    command: str = "synth"                   # whose options a refusal's hint names: a key of HINTS

    def label(self, wav, *, text: str | None = None, where: str = "audio") -> Labelled:
        """Labels of ``wav`` (an ``avdb.corpus.audio.Wav`` at 16 kHz): forced alignment of ``text``,
        or recognition without one; refused below the confidence threshold unless ``force``."""
        from avdb.featurize.mfcc import take_mfcc

        mfcc = take_mfcc(wav.samples, basis=self.basis)[1]
        front, reason = self.choose(mfcc)
        if front == "corpus":
            lab = self._corpus(wav, mfcc, text=text, where=where, reason=reason)
        else:
            lab = self._generic(wav, text=text, where=where, reason=reason)
        conf = lab.confidence or {}
        if conf and not conf.get("ok", True):
            what = "; ".join(conf.get("problems") or ()) or "the labels look wrong"
            said, labelled = HINTS[self.command]
            first = "check the text" if text is not None else said
            hint = (f"{first}, or {labelled}" if front == "generic"
                    else f"{first}, or try --aligner generic if the voice is not the store's speaker")
            if front == "generic" and self.hmm is None and self.choice == "auto":
                hint += " (or, for a voice of the store's own speakers, run `avdb train-aligner`)"
            msg = f"{where}: the {front} front end's labels cannot be trusted: {what}"
            if not self.force:
                raise AvdbError(f"{msg} — {hint}; --force writes them anyway")
            lab = Labelled(lab.phones, lab.words, lab.mode, lab.front_end, lab.reason, lab.confidence,
                           (*lab.warnings, f"{msg} (written anyway: --force)"), lab.recognized)
        return lab

    def choose(self, mfcc: np.ndarray) -> tuple[str, str]:
        """(front end, why) for audio whose CMS MFCCs are ``mfcc`` [T, 16]."""
        if self.choice == "generic":
            return "generic", "--aligner generic"
        if self.choice == "corpus":
            if self.hmm is None:
                raise StoreError(f"--aligner corpus: {self.corpus_error or 'no corpus aligner'} — run "
                                 "`avdb train-aligner`, or use --aligner generic")
            return "corpus", "--aligner corpus"
        if self.hmm is None:
            return "generic", f"auto: {self.corpus_error or 'no corpus aligner'}"
        if self.speakers is None:
            return "corpus", "auto: the store has no speaker model to tell other voices by"
        from avdb.align.speaker import identify

        who = identify(self.speakers, mfcc)
        return ("corpus" if who.speaker is not None else "generic"), f"auto: {who.reason}"

    def _corpus(self, wav, mfcc, *, text, where, reason) -> Labelled:
        from avdb.align.confidence import confidence
        from avdb.align.model import features
        from avdb.align.service import align_features

        assert self.hmm is not None     # choose() picks "corpus" only with a corpus aligner
        res = align_features(self.hmm, features(mfcc), wav.duration_s, text=text, corpus_prons=self.prons,
                             where=where, lexicon=self.lexicon)
        phones = [(iv.label, iv.start_s, iv.end_s) for iv in res.phones]
        conf = confidence(phones=phones, samples=wav.samples, reached_end=True).to_dict()
        if res.unexplained:     # the corpus models' own judgement of the text (align/coverage.py)
            conf = {**conf, "ok": False, "problems": [*conf["problems"], res.unexplained]}
        warnings = tuple(w for w in res.warnings if w != res.unexplained)
        return Labelled(res.phones, res.words, res.mode, "corpus", reason, conf, warnings)

    def _generic(self, wav, *, text, where, reason) -> Labelled:
        from avdb.align.generic import align_text, recognize

        if text is not None:
            g = align_text(wav.samples, text, lexicon=self.lexicon, source=where)
        else:
            g = recognize(wav.samples, source=where)
        return Labelled(g.phone_intervals(), g.word_intervals(), "aligned" if text is not None else "recognized",
                        "generic", reason, g.confidence.to_dict(), tuple(g.notes), g.recognized)


def front_ends(store, *, choice: str = "auto", force: bool = False, lexicon: str | Path | None = None,
               need_prons: bool = True, writes: bool = False, basis=None, command: str = "synth") -> FrontEnds:
    """The front ends of ``store`` for a command: the corpus aligner (if trained), the corpus's
    pronunciations, the speaker model (fitted once per training split, see
    :mod:`avdb.synthesis.derived`) and the user's lexicon."""
    if choice not in FRONT_ENDS:
        raise AvdbError(f"--aligner {choice!r}: use one of {', '.join(FRONT_ENDS)}")
    fe = FrontEnds(choice, force, basis=basis, command=command)
    if lexicon is not None:
        from avdb.align.lexicon import read_lexicon

        fe.lexicon = read_lexicon(lexicon)
    if choice == "generic":
        return fe
    from avdb.align.service import load_aligner, pronunciations

    try:
        with store.read() as conn:                 # plain DuckDB: a cold synth loads no SQLAlchemy
            fe.hmm = load_aligner(conn)
            fe.prons = pronunciations(conn) if need_prons else {}
    except StoreError as exc:
        fe.corpus_error = str(exc).split(" — ")[0]
        return fe
    if choice == "auto":
        fe.speakers = speaker_model(store, writes=writes)
    return fe


def speaker_model(store, *, writes: bool = False):
    """The store's speaker model (``avdb/align/speaker.py``: a GMM per speaker, thresholds from
    held-out training takes), fitted once per training split (:mod:`avdb.synthesis.derived`);
    None when the store has no training takes."""
    from avdb.align.speaker import SpeakerModel, fit_speakers
    from avdb.store.frames_io import mfcc_by_take
    from avdb.store.units_io import content_fingerprint, take_sentences, train_takes
    from avdb.synthesis.derived import derived

    with store.read() as duck:
        state = content_fingerprint(duck)
        takes = train_takes(duck)
        sentence = take_sentences(duck)
    if not takes:
        return None

    def fit() -> SpeakerModel:
        # One array per sentence (its repetitions together), so the held-out part that calibrates a
        # speaker's threshold is sentences the first fit never heard, as a new recording's is.
        with store.read() as conn:
            mfcc = mfcc_by_take(conn, "t.split = 'train'")
        groups: dict[str, dict[int | str, list[np.ndarray]]] = {}   # speaker → sentence (or take) → MFCCs
        for k in sorted(mfcc):
            if k in takes:
                se = sentence.get(k)
                key: int | str = se if se is not None else f"take {k}"
                groups.setdefault(takes[k][1], {}).setdefault(key, []).append(mfcc[k][1])
        return fit_speakers({spk: [np.vstack(parts) for parts in by.values()] for spk, by in groups.items()})

    def to_json(m: SpeakerModel) -> dict:
        return {k: np.asarray(v).tolist() for k, v in m.to_arrays().items()}

    def from_json(d: dict) -> SpeakerModel:
        return SpeakerModel.from_arrays({k: np.asarray(v) for k, v in d.items()})

    return derived(store, SPEAKER_KEY, state, fit, writes=writes, to_json=to_json, from_json=from_json)


def label_to_textgrid(store, audio: str | Path, out: str | Path, *, text: str | None = None,
                      text_file: str | Path | None = None, choice: str = "auto", lexicon: str | Path | None = None,
                      force: bool = False) -> dict:
    """``avdb align``: label ``audio`` with a front end and write the phones (and words) as a TextGrid."""
    from avdb.corpus.audio import read_wav
    from avdb.corpus.files import read_text
    from avdb.corpus.labels import write_textgrid
    from avdb.formats.outpath import check_output_file
    from avdb.outputs import refuse_reads

    if text is not None and text_file is not None:
        raise AvdbError("give --text or --text-file, not both")
    check_output_file(out, suffixes=(".TextGrid",))
    refuse_reads(out, {"the store": getattr(store, "path", None), "the recording": audio, "the text file": text_file,
                       "the lexicon": lexicon})
    if text_file is not None:
        text = read_text(text_file, limit=1 << 20, what="text file", fix="give the words of this recording only")
    wav = read_wav(audio)
    fe = front_ends(store, choice=choice, force=force, lexicon=lexicon, need_prons=text is not None, command="align")
    lab = fe.label(wav, text=text, where=str(audio))
    write_textgrid(out, {"phones": lab.phones, **({"words": lab.words} if lab.words else {})}, xmax=wav.duration_s)
    return {"out": str(out), "phones": len(lab.phones), "words": len(lab.words), "mode": lab.mode,
            **lab.to_json(), "text": lab.describe(), "warnings": list(lab.warnings)}
