"""Writing and reading corpus data: sessions, takes, labels, frames and units.

All per-frame data moves in bulk (:func:`avdb.store.db.insert_arrays`). Callers hold the
transaction: :func:`write_session` inside one ``store.begin()`` block is all-or-nothing.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import numpy as np
import sqlalchemy as sa

from avdb.config import FAP_COLUMNS, MFCC_COLUMNS
from avdb.store import schema as s
from avdb.store.db import fetch_arrays, insert_arrays, next_id
from avdb.store.splits import invalidate_stats

DERIVED_TABLES = ("units", "stats_cache")


def session_row(conn: sa.Connection, name: str):
    return conn.execute(sa.select(s.sessions).where(s.sessions.c.name == name)).mappings().first()


def get_or_create(conn, table: sa.Table, key: str, value, **extra) -> int:
    row = conn.execute(sa.select(table.c.id).where(table.c[key] == value)).first()
    if row:
        values = {k: v for k, v in extra.items() if v is not None}
        if values:
            conn.execute(table.update().where(table.c.id == row[0]).values(**values))
        return int(row[0])
    new = next_id(conn, table)
    conn.execute(table.insert().values(id=new, **{key: value}, **extra))
    return new


def take_audio_path(conn, take_id: int) -> str | None:
    """Where take ``take_id``'s audio was imported from (a ``.wav``, or HPRC's ``.mat``), or None."""
    row = conn.execute(sa.select(s.takes.c.audio_path).where(s.takes.c.id == take_id)).first()
    return None if row is None else str(row[0])


def take_session_face(conn, take_id: int) -> tuple[str, float | None, float | None] | None:
    """(neutral_json, fapu_mns, fapu_mw) of the session of take ``take_id``, or None."""
    row = conn.execute(sa.select(s.sessions.c.neutral_json, s.sessions.c.fapu_mns, s.sessions.c.fapu_mw)
                       .join_from(s.sessions, s.takes, s.takes.c.session_id == s.sessions.c.id)
                       .where(s.takes.c.id == take_id)).first()
    return None if row is None else (row[0], row[1], row[2])


def speech_totals(conn) -> tuple[float, int]:
    """(seconds of speech, takes) of the whole store."""
    total, n = conn.execute(sa.select(sa.func.coalesce(sa.func.sum(s.takes.c.duration_s), 0.0),
                                      sa.func.count())).first()
    return float(total), int(n)


def take_nearest(conn, split: str, duration_s: float) -> str | None:
    """The audio path of the take of ``split`` whose length is nearest ``duration_s`` (lowest id on
    ties), or None when the split has no takes."""
    return conn.execute(sa.select(s.takes.c.audio_path).where(s.takes.c.split == split)
                        .order_by(sa.func.abs(s.takes.c.duration_s - duration_s), s.takes.c.id).limit(1)).scalar()


def take_ids_of_session(conn, session_id: int) -> list[int]:
    return [r[0] for r in conn.execute(sa.select(s.takes.c.id).where(s.takes.c.session_id == session_id))]


def delete_session(conn: sa.Connection, session_id: int) -> int:
    """Remove a session and every row that hangs off its takes; returns the take count."""
    ids = take_ids_of_session(conn, session_id)
    if ids:
        for table in (s.phones, s.words, s.mfcc_frames, s.fap_frames, s.units,
                      s.synth_units, s.synth_frames):
            conn.execute(table.delete().where(table.c.take_id.in_(ids)))
        conn.execute(s.takes.delete().where(s.takes.c.id.in_(ids)))
    conn.execute(s.sessions.delete().where(s.sessions.c.id == session_id))
    invalidate_stats(conn)
    return len(ids)


@dataclass(frozen=True)
class TakeRecord:
    """One take as the store writes it: plain values and arrays (built by ``avdb.importer``)."""

    name: str
    sentence: str | None
    text: str | None
    repetition: int | None
    split: str
    duration_s: float              # s
    audio_path: str
    sample_rate: int               # Hz of the source file
    content_hash: str
    gaps_filled: int
    phones: list[tuple]            # (label, phone, class, is_vowel, start_s, end_s)
    phone_source: str              # 'textgrid' (imported labels) | 'aligned' (labelled by avdb)
    words: list[tuple]             # (label, start_s, end_s)
    mfcc_t: np.ndarray             # [shape=(n,)] s
    mfcc: np.ndarray               # [shape=(n, 16)]
    fap_t: np.ndarray              # [shape=(m,)] s
    fap: np.ndarray                # [shape=(m, 15)] FAPU, NaN = not captured (stored as NULL)
    units: np.ndarray              # [shape=(len(phones), 78)] a(u) | first FAPs | last FAPs


@dataclass(frozen=True)
class SessionRecord:
    """One session as the store writes it."""

    speaker: str
    name: str
    source_path: str
    format: str
    mocap_rate: float              # Hz
    fapu: dict[str, float]         # MNS, MW, ENS, ES: mm per FAPU
    fapu_source: str
    neutral_json: str
    config_json: str
    content_hash: str
    takes: list[TakeRecord]


def write_session(conn: sa.Connection, rec: SessionRecord) -> int:
    """Insert one session and all its takes, labels, frames and units (caller holds the transaction)."""
    speaker_id = get_or_create(conn, s.speakers, "name", rec.speaker)
    session_id = next_id(conn, s.sessions)
    conn.execute(s.sessions.insert().values(
        id=session_id, speaker_id=speaker_id, name=rec.name, source_path=rec.source_path,
        format=rec.format, mocap_rate=float(rec.mocap_rate), **_fapu_values(rec.fapu, rec.fapu_source),
        neutral_json=rec.neutral_json, config_json=rec.config_json,
        imported_at=_dt.datetime.now().replace(microsecond=0), content_hash=rec.content_hash))
    takes = rec.takes
    first = next_id(conn, s.takes)
    take_ids = list(range(first, first + len(takes)))
    sentence_ids = sentence_ids_for(conn, [(t.sentence, t.text) for t in takes])
    insert_arrays(conn, "takes", {
        "id": np.array(take_ids, np.int64), "session_id": np.full(len(take_ids), session_id, np.int64),
        "sentence_id": np.array([np.nan if i is None else i for i in sentence_ids], float),
        "repetition": np.array([np.nan if t.repetition is None else t.repetition for t in takes], float),
        "name": np.array([t.name for t in takes], object),
        "split": np.array([t.split for t in takes], object),
        "duration_s": np.array([t.duration_s for t in takes]),
        "audio_path": np.array([t.audio_path for t in takes], object),
        "sample_rate": np.array([t.sample_rate for t in takes], np.int64),
        "content_hash": np.array([t.content_hash for t in takes], object),
        "gaps_filled": np.array([t.gaps_filled for t in takes], np.int64)})
    write_labels(conn, take_ids, [t.phones for t in takes], [t.words for t in takes],
                 sources=[t.phone_source for t in takes])
    write_frames(conn, take_ids, takes)
    write_units(conn, take_ids, [t.units for t in takes])
    invalidate_stats(conn)
    return session_id


def replace_features(conn: sa.Connection, session_id: int, takes: list[TakeRecord],
                     fapu: dict[str, float], fapu_source: str, config_json: str | None = None) -> int:
    """``avdb featurize``: swap the frames and units of a stored session's takes (by name), and
    the session's recorded configuration when given (the settings they were computed with)."""
    ids = dict(conn.execute(sa.select(s.takes.c.name, s.takes.c.id)
                            .where(s.takes.c.session_id == session_id)).all())
    take_ids = [ids[t.name] for t in takes]
    for table in (s.mfcc_frames, s.fap_frames, s.units):
        conn.execute(table.delete().where(table.c.take_id.in_(take_ids)))
    write_frames(conn, take_ids, takes)
    write_units(conn, take_ids, [t.units for t in takes])
    values = _fapu_values(fapu, fapu_source) | ({"config_json": config_json} if config_json else {})
    conn.execute(s.sessions.update().where(s.sessions.c.id == session_id).values(**values))
    invalidate_stats(conn)
    return len(take_ids)


def _fapu_values(fapu: dict[str, float], source: str) -> dict:
    return {"fapu_mns": fapu.get("MNS"), "fapu_mw": fapu.get("MW"), "fapu_ens": fapu.get("ENS"),
            "fapu_es": fapu.get("ES"), "fapu_source": source}


def sentence_ids_for(conn, pairs: list[tuple[str | None, str | None]]) -> list[int | None]:
    """Ids of sentence codes (created in bulk when new); None for takes without a sentence."""
    codes = {c: t for c, t in pairs if c}
    if not codes:
        return [None] * len(pairs)
    have = dict(conn.execute(sa.select(s.sentences.c.code, s.sentences.c.id)
                             .where(s.sentences.c.code.in_(list(codes)))).all())
    new = [c for c in codes if c not in have]
    if new:
        first = next_id(conn, s.sentences)
        conn.execute(s.sentences.insert(), [{"id": first + i, "code": c, "text": codes[c]} for i, c in enumerate(new)])
        have.update({c: first + i for i, c in enumerate(new)})
    return [have[c] if c else None for c, _ in pairs]


def write_labels(conn, take_ids: list[int], rows_per_take, words_per_take, *, sources: list[str] | None = None) -> None:
    """Phones (label, phone, class, is_vowel, start, end rows) and words of several takes, in bulk;
    ``sources`` per take: 'textgrid' (default) or 'aligned' (phones.source)."""
    def cat(per_take, get):
        return [get(r) for rows in per_take for r in rows]

    tid = np.concatenate([np.full(len(r), t, np.int32) for t, r in zip(take_ids, rows_per_take)] + [np.zeros(0, np.int32)])
    if len(tid):
        insert_arrays(conn, "phones", {
            "take_id": tid, "idx": np.concatenate([np.arange(len(r), dtype=np.int32) for r in rows_per_take]),
            "label": np.array(cat(rows_per_take, lambda r: r[0]), object),
            "phone": np.array(cat(rows_per_take, lambda r: r[1]), object),
            "phone_class": np.array(cat(rows_per_take, lambda r: r[2]), object),
            "is_vowel": np.array(cat(rows_per_take, lambda r: r[3]), bool),
            "start_s": np.array(cat(rows_per_take, lambda r: r[4]), float),
            "end_s": np.array(cat(rows_per_take, lambda r: r[5]), float),
            "source": np.array([src for src, r in zip(sources or ["textgrid"] * len(rows_per_take), rows_per_take)
                                for _ in r], object)})
    wid = np.concatenate([np.full(len(w), t, np.int32) for t, w in zip(take_ids, words_per_take)] + [np.zeros(0, np.int32)])
    if len(wid):
        insert_arrays(conn, "words", {
            "take_id": wid, "idx": np.concatenate([np.arange(len(w), dtype=np.int32) for w in words_per_take]),
            "label": np.array(cat(words_per_take, lambda w: w[0]), object),
            "start_s": np.array(cat(words_per_take, lambda w: w[1]), float),
            "end_s": np.array(cat(words_per_take, lambda w: w[2]), float)})


def _frames_of(take_ids, feats, t_attr: str, x_attr: str, columns) -> dict[str, np.ndarray]:
    tid = np.concatenate([np.full(len(getattr(f, t_attr)), t, np.int32) for t, f in zip(take_ids, feats)])
    out = {"take_id": tid,
           "frame": np.concatenate([np.arange(len(getattr(f, t_attr)), dtype=np.int32) for f in feats]),
           "t_s": np.concatenate([getattr(f, t_attr) for f in feats])}
    x = np.vstack([getattr(f, x_attr) for f in feats])
    out.update({c: np.ascontiguousarray(x[:, j]) for j, c in enumerate(columns)})
    return out


def write_frames(conn, take_ids: list[int], feats) -> None:
    """MFCC and FAP frames of several takes in one bulk insert per table (NaN FAP → NULL)."""
    if not take_ids:
        return
    insert_arrays(conn, "mfcc_frames", _frames_of(take_ids, feats, "mfcc_t", "mfcc", MFCC_COLUMNS))
    insert_arrays(conn, "fap_frames", _frames_of(take_ids, feats, "fap_t", "fap", FAP_COLUMNS))


def write_units(conn, take_ids: list[int], vectors: list[np.ndarray]) -> None:
    """Units of ``take_ids`` (one per phone, in phone order; ``vectors`` from ``featurize``),
    neighbours and classes by SQL window functions, vectors in bulk."""
    if not take_ids:
        return
    ph = fetch_arrays(conn, "SELECT take_id, idx FROM phones WHERE take_id IN ("
                      + ",".join(map(str, take_ids)) + ") ORDER BY take_id, idx")
    order = np.argsort(np.array(take_ids), kind="stable")
    vec = np.vstack([vectors[k] for k in order])
    if len(vec) != len(ph["take_id"]):
        raise ValueError(f"{len(vec)} unit vectors for {len(ph['take_id'])} phones")
    cols = {"take_id": ph["take_id"], "idx": ph["idx"]}
    cols.update({f"v{j}": vec[:, j] for j in range(vec.shape[1])})
    lst = lambda lo, hi: "[" + ", ".join(f"v.v{j}" for j in range(lo, hi)) + "]"  # noqa: E731
    first = next_id(conn, s.units)
    insert_arrays(conn, "units", cols, statement=f"""
        INSERT INTO units
        SELECT {first} - 1 + row_number() OVER (ORDER BY p.take_id, p.idx) AS id,
               p.take_id, p.idx, p.phone, p.phone_class, p.is_vowel,
               lag(p.phone) OVER w, lead(p.phone) OVER w, lag(p.phone, 2) OVER w, lead(p.phone, 2) OVER w,
               lag(p.phone_class) OVER w, lead(p.phone_class) OVER w,
               p.start_s, p.end_s, {lst(0, 48)}, {lst(48, 63)}, {lst(63, 78)}
        FROM phones p JOIN {{src}} v ON v.take_id = p.take_id AND v.idx = p.idx
        WINDOW w AS (PARTITION BY p.take_id ORDER BY p.idx)""")


def log_import(conn, path: str, content_hash: str | None, status: str, message: str) -> None:
    conn.execute(s.imports.insert().values(
        id=next_id(conn, s.imports), path=path, content_hash=content_hash, status=status,
        message=message, at=_dt.datetime.now().replace(microsecond=0)))


def table_counts(conn) -> dict[str, int]:
    return {t.name: int(conn.execute(sa.select(sa.func.count()).select_from(t)).scalar())
            for t in s.metadata.sorted_tables}
