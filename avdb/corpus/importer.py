"""Transactional import: validate a whole session, featurize it, then write it in one transaction.

Stages, in order, for each path:
  1. load   — parse and validate every file (``corpus.session`` or an adapter); nothing written
  2. hash   — unchanged content already in the store is a no-op; changed content needs ``replace``
  3. featurize — MFCC, head motion, FAPU, FAPs (``avdb.featurize``)
  4. write  — one transaction: (old session removed when replacing) + every table of the session
  5. log    — every attempt, failures included, gets a row in ``imports``
A failure in any stage leaves the corpus exactly as it was.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from avdb.config import ImportConfig, MfccConfig
from avdb.errors import AvdbError, InputError
from avdb.store.corpus_io import delete_session, log_import, session_row, write_session
from avdb.store.db import Store


@dataclass(frozen=True)
class ImportResult:
    path: str
    session: str | None
    status: str          # imported | replaced | unchanged | failed
    message: str
    takes: int = 0
    frames: int = 0


def load_any(path: Path, fmt: str, cfg: ImportConfig, progress=None, *, require_labels: bool = True):
    """Parse and validate ``path`` in ``fmt`` (auto | session | hprc | mocha | xrmb)."""
    from avdb.corpus import adapters
    from avdb.corpus.session import load_session

    if fmt == "auto":
        fmt = adapters.detect_format(path)
    if fmt == "session":
        return load_session(path, cfg, progress=progress, require_labels=require_labels), {}
    if not require_labels:
        raise InputError(path, f"--align labels avdb session folders only, not {fmt} corpora",
                         fix="import it without --align (its labels come with it)")
    return adapters.load(path, fmt, cfg)


def import_path(store: Store, path: str | Path, *, fmt: str = "auto", replace: bool = False,
                cfg: ImportConfig = ImportConfig(), mfcc_cfg: MfccConfig = MfccConfig(),
                progress: Callable[[int, int], None] | None = None,
                align: bool = False, say: Callable[[str], None] | None = None,
                _after_partial_write: Callable[[], None] | None = None) -> ImportResult:
    """Import one session folder (or adapter input) into ``store``; never leaves a half import.

    ``align``: takes without a TextGrid are labelled from their text by avdb's aligner (issue 17);
    ``say`` hears its progress lines."""
    from avdb.featurize.session import featurize_session

    path = Path(path)
    content_hash = None
    try:
        data, fapu_defaults = load_any(path, fmt, cfg, progress, require_labels=not align)
        # --- issue 17 hook (self-labelling): validate the texts now, align after the hash check ---
        plan = None
        if align:
            from avdb.align.selflabel import plan_alignment

            plan = plan_alignment(data)
            data = plan.data
        # --- end of hook ---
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
            if plan is not None:   # --- issue 17 hook: label the unlabelled takes (nothing written yet) ---
                from avdb.align.selflabel import label_session

                data, summary = label_session(plan, say=say)
            feats = featurize_session(data, mfcc_cfg=mfcc_cfg, fapu_defaults=fapu_defaults)
            frames = sum(len(t.fap_t) + len(t.mfcc_t) for t in feats.takes)
            with store.begin() as conn:
                if old is not None:
                    delete_session(conn, old["id"])
                write_session(conn, data, feats, source_path=str(path.resolve()))
                if _after_partial_write is not None:
                    _after_partial_write()
                log_import(conn, str(path), content_hash, "replaced" if old is not None else "imported",
                           f"{len(data.takes)} takes")
            verb = "replaced" if old is not None else "imported"
            gaps = sum(t.gaps_filled for t in data.takes)
            msg = f"{verb} session {name!r}: {len(data.takes)} takes, {frames} frames"
            if gaps:
                msg += f", {gaps} missing marker frames interpolated"
            if summary:
                msg += f"\n{summary}"
            for w in data.warnings:
                msg += f"\nwarning: {w}"
            return ImportResult(str(path), name, verb, msg, len(data.takes), frames)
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


def refresh_features(store: Store, *, takes: list[str] | None = None,
                     mfcc_cfg: MfccConfig = MfccConfig()) -> list[str]:
    """``avdb featurize``: recompute frames and units of stored sessions from their source files.

    Splits and names stay as they are. A session whose source files changed since import is
    refused (import it again with ``--replace``). Idempotent.
    """
    import json

    import sqlalchemy as sa

    from avdb.featurize.session import featurize_session
    from avdb.store import schema as s
    from avdb.store.corpus_io import invalidate_stats, write_frames, write_units

    with store.connect() as conn:
        sessions = conn.execute(sa.select(s.sessions)).mappings().all()
        if takes:
            wanted = {r[0] for r in conn.execute(sa.select(s.takes.c.session_id).where(s.takes.c.name.in_(takes)))}
            sessions = [r for r in sessions if r["id"] in wanted]
    out = []
    for row in sessions:
        fmt = json.loads(row["config_json"]).get("format", "session")
        with store.connect() as conn:    # --- issue 17 hook: aligned sessions keep their stored labels ---
            aligned = conn.exec_driver_sql("SELECT count(*) FROM phones p JOIN takes t ON t.id = p.take_id "
                                           "WHERE t.session_id = ? AND p.source = 'aligned'", (row["id"],)).scalar()
        data, defaults = load_any(Path(row["source_path"]), fmt, ImportConfig(), require_labels=not aligned)
        if aligned:
            from avdb.align.selflabel import plan_alignment, restore_labels

            data = plan_alignment(data).data
            if data.content_hash == row["content_hash"]:
                with store.connect() as conn:
                    data = restore_labels(conn, row["id"], data)
        # --- end of hook ---
        if data.content_hash != row["content_hash"]:
            raise InputError(row["source_path"], f"source files of session {row['name']!r} changed since import",
                             fix="run `avdb import --replace` on it instead")
        feats = featurize_session(data, mfcc_cfg=mfcc_cfg, fapu_defaults=defaults)
        with store.begin() as conn:
            ids = dict(conn.execute(sa.select(s.takes.c.name, s.takes.c.id)
                                    .where(s.takes.c.session_id == row["id"])).all())
            take_ids = [ids[t.name] for t in data.takes]
            for table in (s.mfcc_frames, s.fap_frames, s.units):
                conn.execute(table.delete().where(table.c.take_id.in_(take_ids)))
            write_frames(conn, take_ids, feats.takes)
            write_units(conn, take_ids, feats.takes)
            conn.execute(s.sessions.update().where(s.sessions.c.id == row["id"]).values(
                fapu_mns=feats.fapu.get("MNS"), fapu_mw=feats.fapu.get("MW"), fapu_ens=feats.fapu.get("ENS"),
                fapu_es=feats.fapu.get("ES"), fapu_source=feats.fapu_source))
            invalidate_stats(conn)
        out.append(f"featurized session {row['name']!r}: {len(take_ids)} takes")
    return out
