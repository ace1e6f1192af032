"""Self-labelling of sessions with transcripts only (``avdb import DIR --align``, DESIGN.md §12).

Two steps, both before anything is written:

* :func:`plan_alignment` — validation only (fast): every take without a TextGrid needs text in
  ``takes.tsv`` (the session's neutral take may have none: it is silence), every word needs a
  pronunciation (CMUdict or the session's ``lexicon.txt``; all missing words in one error). The
  plan's content hash covers the texts, the lexicon and the aligner settings, so re-importing an
  unchanged session is a no-op and a changed lexicon needs ``--replace``.
* :func:`label_session` — train phone HMMs from a flat start on the session's transcripts (its
  labelled takes, if any, seed them) and force-align every unlabelled take; a take whose text
  plainly does not cover its speech is refused. Returns the session with phones and words filled
  in (``label_source = 'aligned'``), ready for featurize and the importer's write.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from avdb.align.lexicon import LEXICON_FILE, Lexicon, is_silence_text, session_lexicon, transcribe
from avdb.config import LIMITS, MfccConfig, SelfLabelConfig, to_json
from avdb.corpus.files import exists, read_bytes
from avdb.corpus.labels import Interval
from avdb.corpus.phones import avdb_phone, normalise_phone
from avdb.errors import InputError

if TYPE_CHECKING:
    from avdb.corpus.session import SessionData

ALIGNER_VERSION = 4     # bump when self-labelling's output changes for the same input (2: boundary refinement,
                        # 3: the flat start seeded by the generic front end, 4: IPA labels read as ARPAbet)
FEATURE_HOP_S = MfccConfig.hop_s   # frame step of the self-labelling features, s (the MFCC hop)
TOP_DB = 40.0           # log-mel floor, dB below the take's loudest band: weak spectral leakage across a
                        # boundary no longer outweighs the phone's own spectrum. Boundaries within 20 ms,
                        # 22 demo takes: 80 dB 84 %, 55 dB 87 %, 45 dB 90 %, 40 dB 87 %, 35 dB 91 %;
                        # 26 takes of another seed: 80 dB 82 %, 40 dB 86 %
DELTA_WIDTH = 9         # frames of the Δ / ΔΔ regression window (as the label-trained aligner; 5 measured worse)


@dataclass(frozen=True)
class AlignPlan:
    data: SessionData                             # (hash updated)
    to_align: tuple[str, ...]                     # takes labelled from their text
    silent: tuple[str, ...]                       # takes labelled as one silence
    transcripts: dict = field(default_factory=dict)   # take → (words, per word alternative labels)
    notes: tuple[str, ...] = ()
    silence_texts: tuple[str, ...] = ()           # of ``silent``: those whose text says silence (checked)


def _frames(duration_s: float, hop_s: float = 0.010) -> int:
    return int(duration_s / hop_s) + 1


def plan_alignment(data, *, cfg: SelfLabelConfig = SelfLabelConfig()) -> AlignPlan:
    """Check that every unlabelled take of ``data`` can be aligned; nothing heavy is computed."""
    folder = data.spec.folder
    tsv = folder / "takes.tsv"
    unlabelled = [t for t in data.takes if not t.phones]
    missing, silent, notes, texts, said_silence = [], [], [], {}, []
    for t in unlabelled:
        text = (t.text or "").strip()
        if not text or text.lower() == "nan":
            if t.name == data.spec.neutral:
                silent.append(t.name)
                notes.append(f"take {t.name!r} (the session's neutral take) has no text: labelled as silence")
            else:
                missing.append(t.name)
        elif is_silence_text(text):
            silent.append(t.name)
            said_silence.append(t.name)
        else:
            texts[t.name] = text
    if missing:
        raise InputError(tsv, f"{len(missing)} take{'s have' if len(missing) > 1 else ' has'} neither a TextGrid "
                         f"nor text to align: {', '.join(missing[:10])}{' …' if len(missing) > 10 else ''}",
                         fix="write what is said in the 'text' column of takes.tsv (or 'sil' for a silent take), "
                             "or add the takes' TextGrids")
    lexicon = session_lexicon(folder) if texts else Lexicon()
    transcripts = transcribe(texts, lexicon, tsv_path=tsv, lexicon_path=folder / LEXICON_FILE)
    for name, t in ((t.name, t) for t in unlabelled if t.name in transcripts):
        n_phones = 2 + sum(len(alts[0]) for alts in transcripts[name][1])
        if 3 * (n_phones - 2) > _frames(t.audio.duration_s):
            raise InputError(t.audio_path, f"its text has {n_phones - 2} phones, too many for "
                             f"{t.audio.duration_s:.2f} s of audio (each phone needs ≥ 30 ms)",
                             fix=f"check the text of take {name!r} in takes.tsv")
    if not unlabelled:          # nothing to align: the session imports as it would without --align
        return AlignPlan(data, (), (), {}, ())
    h = hashlib.sha256(data.content_hash.encode())
    h.update(f"align v{ALIGNER_VERSION} {to_json(cfg)}".encode())
    lex = folder / LEXICON_FILE
    if exists(lex):                     # (read as every input is: a FIFO or a link to nothing is named)
        h.update(read_bytes(lex, limit=LIMITS.max_text_bytes, what="lexicon", fix="keep lexicon.txt under 1 MiB"))
    new = dataclasses.replace(data, content_hash=h.hexdigest())
    return AlignPlan(new, tuple(transcripts), tuple(silent), transcripts, tuple(notes), tuple(said_silence))


def aligner_features(samples, *, rate: int = 16000) -> np.ndarray:
    """Self-labelling features [T, 51]: CMS MFCC c1…c16 of a log-mel spectrum floored ``TOP_DB`` below
    its maximum, with Δ and ΔΔ over ``DELTA_WIDTH`` frames (as the label-trained aligner), then log energy (dB below the
    take's loudest frame, floored at −60 dB, / 10) with its Δ and ΔΔ — energy marks silences and
    stop closures, which c1…c16 lack. Columns: 16 c, 16 Δc, 16 ΔΔc, E, ΔE, ΔΔE."""
    import librosa

    from avdb.align.coverage import frame_energy_db
    from avdb.featurize.mfcc import take_mfcc

    cfg = MfccConfig(hop_s=FEATURE_HOP_S)
    _, c = take_mfcc(samples, cfg=cfg, top_db=TOP_DB)
    e = frame_energy_db(samples, rate=rate)
    e = np.maximum(e - e.max(), -60.0)[: len(c)]
    if len(e) < len(c):
        e = np.r_[e, np.full(len(c) - len(e), e[-1] if len(e) else -60.0)]
    m = np.column_stack([c, e / 10.0]).T                 # [17, T]: c1…c16, energy
    width = DELTA_WIDTH if m.shape[1] >= DELTA_WIDTH else max(3, m.shape[1] - (1 - m.shape[1] % 2))
    d1 = librosa.feature.delta(m, width=width, order=1, mode="nearest")
    d2 = librosa.feature.delta(m, width=width, order=2, mode="nearest")
    x = np.vstack([m[:-1], d1[:-1], d2[:-1], m[-1:], d1[-1:], d2[-1:]]).T
    return x.astype(np.float32)


def speech_span(energy, *, below_max: float = 3.5) -> tuple[int, int] | None:
    """First and last + 1 frame whose energy (``aligner_features``' column, dB / 10 below the loudest
    frame) is within ``below_max`` (35 dB) of the loudest; None when there is none."""
    loud = np.flatnonzero(energy > -below_max)
    return (int(loud[0]), int(loud[-1]) + 1) if len(loud) else None


def _silence(take) -> list[Interval]:
    return [Interval(0.0, take.audio.duration_s, "sil")]


def _align_take(t, plan: AlignPlan, hmm, x: np.ndarray, cfg: SelfLabelConfig):
    """One take force-aligned, coverage-checked and refined: (take, refusal note or None, back-offs)."""
    from avdb.align.coverage import text_coverage
    from avdb.align.graphs import force_align
    from avdb.align.refine import move_edges, refine_boundaries

    words, labels = plan.transcripts[t.name]
    prons = [[[normalise_phone(p) for p in alt] for alt in alts] for alts in labels]
    try:
        fa = force_align(hmm, x, t.audio.duration_s, words, prons, labels=labels,
                         optional_silence=cfg.optional_silence, where=f"take {t.name}", hop_s=FEATURE_HOP_S)
    except ValueError:
        raise InputError(t.audio_path, "its text cannot be aligned to the audio (too short for the text)",
                         fix=f"check the text of take {t.name!r} in takes.tsv") from None
    cov = text_coverage(hmm, x, fa.states, hop_s=FEATURE_HOP_S, forced_ll=fa.frame_ll if hmm.contexts else None)
    refused = f"{t.name} ({cov.describe()})" if cov.share > cfg.coverage_refuse else None
    phones, words = fa.phones, fa.words
    if cfg.refine_boundaries:
        phones, moved = refine_boundaries(phones, t.audio.samples, hop_s=FEATURE_HOP_S, top_db=TOP_DB)
        words = move_edges(words, moved)
    return dataclasses.replace(t, phones=phones, words=words, label_source="aligned"), refused, fa.backoff


def takes_to_align(plan: AlignPlan) -> list:
    """The takes of ``plan`` to label from their text, in session order."""
    return [t for t in plan.data.takes if t.name in plan.to_align and t.name not in plan.silent]


def with_labels(plan: AlignPlan, labelled: dict) -> list:
    """The takes of ``plan`` in session order: the silent ones labelled as one silence, those in
    ``labelled`` (name → take) replaced, the rest (labelled by their TextGrids) as they were."""
    return [dataclasses.replace(t, phones=_silence(t), words=[], label_source="aligned") if t.name in plan.silent
            else labelled.get(t.name, t) for t in plan.data.takes]


def _align_takes(plan: AlignPlan, hmm, feats: dict, cfg: SelfLabelConfig):
    """Force-align every take of ``plan`` with ``hmm`` (two threads; the same labels as one):
    (takes, refused take notes, phone back-offs)."""
    from concurrent.futures import ThreadPoolExecutor

    from avdb.align.flatstart import THREADS

    with ThreadPoolExecutor(THREADS) as pool:
        done = list(pool.map(lambda t: _align_take(t, plan, hmm, feats[t.name], cfg), takes_to_align(plan)))
    refused = [note for _, note, _ in done if note]
    backoff = {p: q for _, _, back in done for p, q in back.items()}
    return with_labels(plan, {take.name: take for take, _, _ in done}), refused, backoff


def silence_refusals(plan: AlignPlan, *, cfg: SelfLabelConfig = SelfLabelConfig()) -> list[str]:
    """The takes whose text says silence but which sound like the session's speech — more than
    ``coverage_refuse`` of the take, or more than ``silence_speech_s`` (a cough is fine, a sentence is
    not) — one line each (:func:`avdb.align.coverage.silence_coverage`). Unchecked without a take of
    speech to compare with."""
    from avdb.align.coverage import frame_energy_db, session_levels, silence_coverage

    data = plan.data
    if not plan.silence_texts:
        return []
    levels = session_levels([t.audio.samples for t in data.takes if t.name in plan.to_align
                              or any(avdb_phone(iv.label, data.spec.phone_map, spoken_noise="spn") != "sil"
                                     for iv in t.phones)])
    if levels is None:
        return []
    out = []
    for t in data.takes:
        if t.name in plan.silence_texts:
            cov = silence_coverage(frame_energy_db(t.audio.samples), levels=levels, hop_s=FEATURE_HOP_S)
            if cov.share > cfg.coverage_refuse or cov.unexplained_s > cfg.silence_speech_s:
                out.append(f"{t.name} (its text says silence, but {cov.describe()})")
    return out


def _not_covered(data, refused: list[str]) -> InputError:
    return InputError(data.spec.folder / "takes.tsv",
                      f"the text of {len(refused)} take{'s' if len(refused) > 1 else ''} plainly does not cover "
                      f"the speech: {'; '.join(refused[:5])}{' …' if len(refused) > 5 else ''}",
                      fix="correct the text in takes.tsv (every word said, in order)")


def _fit_seed(spans, T: int):
    """A seed's frame spans clipped to the take's T feature frames (None when none is left)."""
    if not spans:
        return None
    out = [(p, min(a, T - 1), min(b, T)) for p, a, b in spans]
    out = [(p, a, b) for p, a, b in out if b > a]
    return out or None


def label_session(plan: AlignPlan, *, cfg: SelfLabelConfig = SelfLabelConfig(),
                  say: Callable[[str], None] | None = None):
    """Train (flat start) and align: (the SessionData with every take labelled, a one-line summary)."""
    from avdb.align.flatstart import Utterance, train_flat_start
    from avdb.align.kernels import one_thread

    HOP_S = FEATURE_HOP_S
    data = plan.data
    say = say or (lambda _m: None)
    refused = silence_refusals(plan, cfg=cfg)
    if refused and not plan.to_align:
        raise _not_covered(data, refused)
    if not plan.to_align:
        takes = [dataclasses.replace(t, phones=_silence(t), words=[], label_source="aligned")
                 if t.name in plan.silent else t for t in data.takes]
        return (dataclasses.replace(data, takes=takes, warnings=tuple(data.warnings) + plan.notes),
                f"labelled {len(plan.silent)} takes as silence")
    from concurrent.futures import ThreadPoolExecutor

    from avdb.align.flatstart import THREADS

    wanted = [t for t in data.takes if t.phones or t.name in plan.to_align]
    with ThreadPoolExecutor(THREADS) as pool:
        feats = dict(zip([t.name for t in wanted], pool.map(lambda t: aligner_features(t.audio.samples), wanted)))
    seeds = {}
    if cfg.seed != "flat":
        from avdb.align.seed import generic_seeds

        seeds = generic_seeds(takes_to_align(plan), plan.transcripts, hop_s=HOP_S,
                              probe=cfg.seed_probe if cfg.seed == "auto" else None, say=say)
    utts = []
    for t in data.takes:
        if t.name in plan.to_align:
            _, labels = plan.transcripts[t.name]
            prons = [[[normalise_phone(p) for p in alt] for alt in alts] for alts in labels]
            utts.append(Utterance(t.name, feats[t.name], prons, speech=speech_span(feats[t.name][:, 48]),
                                  seed=_fit_seed(seeds.get(t.name), len(feats[t.name]))))
        elif t.phones:
            x = feats[t.name]
            T = len(x)
            spans = [(avdb_phone(iv.label, data.spec.phone_map, spoken_noise="spn"), min(T - 1, int(round(iv.start_s / HOP_S))),
                      min(T, max(int(round(iv.end_s / HOP_S)), int(round(iv.start_s / HOP_S)) + 1))) for iv in t.phones]
            if T >= 3 * len(spans):
                utts.append(Utterance(t.name, x, [], labelled=spans))
    with one_thread():
        hmm = train_flat_start(utts, cfg=cfg, say=say)
        say(f"aligner: aligning {len(plan.to_align)} takes")
        out, not_covered, backoff = _align_takes(plan, hmm, feats, cfg)
    refused += not_covered
    if refused:
        raise _not_covered(data, refused)
    seeded = f", {hmm.summary['seeded']} segmented first by the generic front end" if hmm.summary["seeded"] else ""
    summary = (f"labelled {len(plan.to_align) + len(plan.silent)} takes with avdb's own aligner (flat start on "
               f"{len(utts)} takes{seeded}, {hmm.summary['phones']} phones, final log-likelihood "
               f"{hmm.summary['log_likelihood_per_frame']} per frame)")
    notes = list(plan.notes)
    if backoff:
        notes.append("phones aligned with a model of their class: "
                     + ", ".join(f"{p}→{q}" for p, q in sorted(backoff.items())))
    return dataclasses.replace(data, takes=out, warnings=tuple(data.warnings) + tuple(notes)), summary


def restore_labels(conn, session_id: int, data):
    """``data`` (loaded without TextGrids) with the phones and words stored for its takes: what
    ``avdb featurize`` needs to recompute an aligned session's features without re-aligning."""
    from avdb.store import labels_io

    tk = labels_io.session_takes(conn, session_id)
    names = {int(k): str(n) for k, n in zip(tk["id"], tk["name"])}
    per: dict[str, dict[str, list[Interval]]] = {}
    for table in ("phones", "words"):
        for k, labels in labels_io.session_labels(conn, session_id, table).items():
            per.setdefault(names[k], {})[table] = [Interval(a, b, lab) for lab, a, b in labels]
    takes = []
    for t in data.takes:
        if t.phones:
            takes.append(t)
            continue
        got = per.get(t.name, {})
        if not got.get("phones"):
            raise InputError(t.audio_path, "no TextGrid and no stored labels for this take",
                             fix="import the session again with --align --replace")
        takes.append(dataclasses.replace(t, phones=got["phones"], words=got.get("words", []), label_source="aligned"))
    return dataclasses.replace(data, takes=takes)
