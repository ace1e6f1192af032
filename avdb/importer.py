"""Transactional import, the orchestration of corpus → featurize → store.

``avdb.corpus`` only reads and validates, ``avdb.featurize`` turns arrays into features, and
``avdb.store`` only writes what it is given; this module is where the three meet (as
``pipeline.py`` is for the whole demo).

Stages, in order, for each path:
  1. load   — parse and validate every file (``corpus.session`` or an adapter); nothing written
  2. hash   — unchanged content already in the store is a no-op; changed content needs ``replace``
  3. featurize — MFCC, head motion, FAPU, FAPs (``avdb.featurize``)
  4. write  — one transaction: (old session removed when replacing) + every table of the session
  5. log    — every attempt, failures included, gets a row in ``imports``
A failure in any stage leaves the corpus exactly as it was.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from avdb.calibration import refresh_calibration
from avdb.config import ImportConfig, MfccConfig
from avdb.corpus.adapters import FORMATS
from avdb.errors import AvdbError, InputError
from avdb.progress import Progress, report
from avdb.store.corpus_io import (
    SessionRecord,
    TakeRecord,
    delete_session,
    log_import,
    replace_features,
    session_row,
    write_session,
)
from avdb.store.db import Store
from avdb.wording import plural


@dataclass(frozen=True)
class ImportResult:
    path: str
    session: str | None
    status: str          # imported | replaced | unchanged | failed
    message: str
    takes: int = 0
    fap_frames: int = 0      # motion-capture frames (one FAP row each, at the capture's rate)
    mfcc_frames: int = 0     # 10 ms MFCC frames


@dataclass(frozen=True)
class ImportJob:
    """What one session is made of: a session folder, or one speaker's corpus files."""

    path: Path                  # the folder (or the one file) reported and logged
    fmt: str                    # session | hprc | mocha | xrmb
    files: tuple[Path, ...] = ()   # adapters: the speaker's files


def plan_imports(paths: list[Path], fmt: str = "auto", *, align: bool = False) -> list[ImportJob]:
    """One job per session: each session folder is one, and corpus files are grouped by speaker
    across all ``paths`` (``F01_a.mat F01_b.mat M01_a.mat`` → sessions hprc-F01 and hprc-M01)."""
    from avdb.corpus import adapters

    jobs: list[ImportJob] = []
    by_format: dict[str, list[Path]] = {}
    for p in map(Path, paths):
        f = adapters.detect_format(p) if fmt == "auto" else fmt
        if align and f != "session":
            raise InputError(p, f"--align labels avdb session folders only, not {f} corpora",
                             fix="import it without --align (its labels come with it)")
        if f == "session":
            jobs.append(ImportJob(p, "session"))
        else:
            by_format.setdefault(f, []).append(p)
    for f, ps in by_format.items():
        for files in adapters.group_by_speaker(ps, f):
            folder = files[0].parent if len(files) > 1 or len(ps) > 1 or ps[0].is_dir() else files[0]
            jobs.append(ImportJob(folder, f, tuple(files)))
    return jobs


def load_job(job: ImportJob, cfg: ImportConfig, progress=None, *, require_labels: bool = True):
    """Parse and validate one session (nothing is written). ``require_labels=False`` lets takes
    without a TextGrid through (``--align`` labels them from their text)."""
    from avdb.corpus import adapters
    from avdb.corpus.session import load_session

    if job.fmt == "session":
        return load_session(job.path, cfg, progress=progress, require_labels=require_labels), {}
    return adapters.load(list(job.files), job.fmt, cfg)


def import_paths(store: Store, paths: list[Path], *, fmt: str = "auto", replace: bool = False,
                 cfg: ImportConfig = ImportConfig(), progress: Progress | None = None, align: bool = False,
                 say: Callable[[str], None] | None = None, aligner: str = "auto") -> Iterator[ImportResult]:
    """``avdb import PATH…``: every session the paths hold, one transaction each, in order.

    aligner : with ``align``, who labels the takes without a TextGrid: ``auto`` / ``corpus`` —
    models trained on the session itself (a session is its own speaker's corpus); ``generic`` —
    the generic English front end."""
    if fmt not in ("auto",) + FORMATS:
        raise AvdbError(f"--format {fmt!r}: use one of auto, {', '.join(FORMATS)}")
    if aligner not in ("auto", "corpus", "generic"):
        raise AvdbError(f"--aligner {aligner!r}: use one of auto, corpus, generic")
    if aligner != "auto" and not align:
        raise AvdbError("--aligner chooses who labels takes without a TextGrid: give it with --align")
    jobs = plan_imports(paths, fmt, align=align)
    for k, job in enumerate(jobs):
        try:
            yield import_job(store, job, replace=replace, cfg=cfg, progress=progress, align=align, say=say,
                             aligner=aligner)
        except AvdbError:                 # (the sessions after it were dropped without a word)
            if say is not None and k + 1 < len(jobs):
                say(f"not tried: {', '.join(str(j.path) for j in jobs[k + 1:])} — after the session that failed "
                    "(below); fix it and run the command again: the sessions imported are kept and skipped")
            raise


def import_path(store: Store, path: str | Path, *, fmt: str = "auto", replace: bool = False,
                cfg: ImportConfig = ImportConfig(), progress: Progress | None = None, align: bool = False,
                say: Callable[[str], None] | None = None) -> ImportResult:
    """Import one session folder (or one speaker's corpus files) into ``store``."""
    jobs = plan_imports([Path(path)], fmt, align=align)
    if len(jobs) != 1:
        speakers = ", ".join(j.files[0].stem.split("_")[0] for j in jobs)
        raise InputError(path, f"holds {len(jobs)} speakers' sessions ({speakers})", fix="use import_paths")
    return import_job(store, jobs[0], replace=replace, cfg=cfg, progress=progress, align=align, say=say)


def import_job(store: Store, job: ImportJob, *, replace: bool = False, cfg: ImportConfig = ImportConfig(),
               mfcc_cfg: MfccConfig = MfccConfig(), progress: Progress | None = None, align: bool = False,
               say: Callable[[str], None] | None = None, aligner: str = "auto") -> ImportResult:
    """Import one session; never leaves a half import (the attempt is logged either way).

    ``progress`` sees the stages ``reading NAME`` (per take), ``featurizing NAME`` and ``writing NAME``.
    ``align``: takes without a TextGrid are labelled from their text by avdb's own aligner (flat-start
    training on the session, DESIGN.md §12); ``say`` hears the training's progress lines."""
    from avdb.featurize.session import featurize_session

    path = job.path
    label = path.name or str(path)
    content_hash = None
    try:
        data, fapu_defaults = load_job(job, cfg, lambda d, t: report(progress, f"reading {label}", d, t),
                                       require_labels=not align)
        plan = None
        if align:       # validate the texts now (before the hash check); align only when writing
            from avdb.align.selflabel import plan_alignment

            plan = plan_alignment(data)
            data = plan.data
        content_hash = data.content_hash
        name = data.spec.name
        with store.connect() as conn:
            old = session_row(conn, name)
        if old is not None and old["content_hash"] == content_hash:
            result = ImportResult(str(path), name, "unchanged",
                                  f"session {name!r} is already in the store with the same content; nothing to do")
        elif old is not None and not replace:
            raise InputError(path, f"session {name!r} is already in the store with different content",
                             fix="pass --replace to swap it for this version")
        else:
            summary = None
            if plan is not None and aligner == "generic":
                from avdb.align.generic_session import label_session_generic

                data, summary = label_session_generic(plan, say=say)
            elif plan is not None:
                from avdb.align.selflabel import label_session

                data, summary = label_session(plan, say=say)
            report(progress, f"featurizing {label}", 0, 0)
            feats = featurize_session(data, mfcc_cfg=mfcc_cfg, fapu_defaults=fapu_defaults)
            report(progress, f"writing {label}", 0, 0)
            n_fap = sum(len(t.fap_t) for t in feats.takes)
            n_mfcc = sum(len(t.mfcc_t) for t in feats.takes)
            with store.begin() as conn:
                if old is not None:
                    delete_session(conn, old["id"])
                write_session(conn, session_record(data, feats, source_path=str(path.resolve())))
                refresh_calibration(conn)          # the ARKit calibration of the training split as it now is
                log_import(conn, str(path), content_hash, "replaced" if old is not None else "imported",
                           plural(len(data.takes), "take"))
            verb = "replaced" if old is not None else "imported"
            gaps = sum(t.gaps_filled for t in data.takes)
            speech = sum(t.audio.duration_s for t in data.takes)
            rate = data.takes[0].markers.rate
            msg = (f"{verb} session {name!r}: {plural(len(data.takes), 'take')}, {speech:.1f} s of speech, "
                   f"{n_fap} motion frames at {rate:g} Hz (one FAP row each), {n_mfcc} MFCC frames")
            if gaps:
                msg += f", {plural(gaps, 'missing marker frame')} interpolated"
            if summary:
                msg += f"\n{summary}"
            for w in data.warnings:
                msg += f"\nwarning: {w}"
            return ImportResult(str(path), name, verb, msg, len(data.takes), n_fap, n_mfcc)
    except AvdbError as exc:
        with store.begin() as conn:
            log_import(conn, str(path), content_hash, "failed", str(exc))
        raise
    except Exception as exc:
        with store.begin() as conn:
            log_import(conn, str(path), content_hash, "failed", f"{exc.__class__.__name__}: {exc}")
        raise
    with store.begin() as conn:
        log_import(conn, str(path), content_hash, result.status, result.message)
    return result


def take_records(data, feats) -> list[TakeRecord]:
    """The store's view of a featurized session's takes (``corpus.SessionData`` + features)."""
    from avdb.corpus.session import phone_rows

    return [TakeRecord(
        name=t.name, sentence=t.sentence, text=t.text, repetition=t.repetition, split=t.split,
        duration_s=t.audio.duration_s, audio_path=t.audio_path, sample_rate=t.audio.source_rate,
        content_hash=t.content_hash, gaps_filled=t.gaps_filled,
        phones=phone_rows(t.phones, data.spec.phone_map), phone_source=t.label_source,
        words=[(w.label, w.start_s, w.end_s) for w in t.words],
        mfcc_t=f.mfcc_t, mfcc=f.mfcc, fap_t=f.fap_t, fap=f.fap, units=f.units)
        for t, f in zip(data.takes, feats.takes)]


def session_config_json(spec) -> str:
    """The session's settings as stored in ``sessions.config_json``."""
    return json.dumps({**spec.to_json_dict(), **({"files": list(spec.files)} if spec.files else {})})


def session_record(data, feats, *, source_path: str) -> SessionRecord:
    spec = data.spec
    return SessionRecord(
        speaker=spec.speaker, name=spec.name, source_path=source_path, format=spec.format,
        mocap_rate=float(data.takes[0].markers.rate), fapu=feats.fapu, fapu_source=feats.fapu_source,
        neutral_json=json.dumps({"fdp": feats.neutral, "source": feats.neutral_source}),
        config_json=session_config_json(spec), content_hash=data.content_hash,
        takes=take_records(data, feats))


def refresh_features(store: Store, *, takes: list[str] | None = None,
                     mfcc_cfg: MfccConfig = MfccConfig()) -> list[str]:
    """``avdb featurize``: recompute frames and units of stored sessions from their source files.

    Splits and names stay as they are. A session whose source files changed since import is
    refused (import it again with ``--replace``). Idempotent.
    """
    from avdb.featurize.session import featurize_session
    from avdb.store.corpus_ops import aligned_takes, sessions_of_takes

    with store.connect() as conn:
        sessions = sessions_of_takes(conn, takes)
        if takes:                         # (an unknown take was "no sessions to featurize", exit 0)
            from avdb.store.corpus_ops import unknown_takes

            if missing := unknown_takes(conn, takes):
                raise AvdbError(f"--take {', '.join(missing)}: no such take in the store — check the name "
                                "(`avdb sql` lists the takes' names)")
    out = []
    for row in sessions:
        config = json.loads(row["config_json"])
        job = ImportJob(Path(row["source_path"]), config.get("format", "session"),
                        tuple(Path(f) for f in config.get("files", ())))
        if job.fmt != "session" and not job.files:   # stored before sessions kept their file list
            job = plan_imports([job.path], job.fmt)[0]
        with store.connect() as conn:
            aligned = aligned_takes(conn, row["id"])
        data, defaults = load_job(job, ImportConfig(), require_labels=not aligned)
        if aligned:                                   # self-labelled sessions keep their stored labels
            from avdb.align.selflabel import plan_alignment, restore_labels

            data = plan_alignment(data).data
            if data.content_hash == row["content_hash"]:
                with store.connect() as conn:
                    data = restore_labels(conn, row["id"], data)
        if data.content_hash != row["content_hash"]:
            raise InputError(row["source_path"], f"source files of session {row['name']!r} changed since import",
                             fix="run `avdb import --replace` on it instead")
        feats = featurize_session(data, mfcc_cfg=mfcc_cfg, fapu_defaults=defaults)
        with store.begin() as conn:
            n = replace_features(conn, row["id"], take_records(data, feats), feats.fapu, feats.fapu_source,
                                 session_config_json(data.spec))
            refresh_calibration(conn)
        out.append(f"featurized session {row['name']!r}: {plural(n, 'take')}")
    return out
