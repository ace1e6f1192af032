"""Writing and reading corpus data: sessions, takes, labels, frames and units.

All per-frame data moves in bulk (:func:`avdb.store.db.insert_arrays`). Callers hold the
transaction: :func:`write_session` inside one ``store.begin()`` block is all-or-nothing.
"""

from __future__ import annotations

import datetime as _dt
import json

import numpy as np
import sqlalchemy as sa

from avdb.config import FAP_COLUMNS, MFCC_COLUMNS
from avdb.store import schema as s
from avdb.store.db import fetch_arrays, insert_arrays, next_id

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


def invalidate_stats(conn: sa.Connection) -> None:
    conn.execute(s.stats_cache.delete())


def write_session(conn: sa.Connection, data, feats, *, source_path: str) -> int:
    """Insert one featurized session (``corpus.SessionData`` + ``featurize.SessionFeatures``)."""
    from avdb.corpus.session import phone_rows

    spec = data.spec
    speaker_id = get_or_create(conn, s.speakers, "name", spec.speaker)
    session_id = next_id(conn, s.sessions)
    conn.execute(s.sessions.insert().values(
        id=session_id, speaker_id=speaker_id, name=spec.name, source_path=source_path,
        format=spec.format, mocap_rate=float(data.takes[0].markers.rate),
        fapu_mns=feats.fapu.get("MNS"), fapu_mw=feats.fapu.get("MW"), fapu_ens=feats.fapu.get("ENS"),
        fapu_es=feats.fapu.get("ES"), fapu_source=feats.fapu_source,
        neutral_json=json.dumps({"fdp": feats.neutral, "source": feats.neutral_source}),
        config_json=json.dumps(spec.to_json_dict()), imported_at=_dt.datetime.now().replace(microsecond=0),
        content_hash=data.content_hash))
    first = next_id(conn, s.takes)
    take_ids = list(range(first, first + len(data.takes)))
    sentence_ids = sentence_ids_for(conn, [(t.sentence, t.text) for t in data.takes])
    insert_arrays(conn, "takes", {
        "id": np.array(take_ids, np.int64), "session_id": np.full(len(take_ids), session_id, np.int64),
        "sentence_id": np.array([np.nan if i is None else i for i in sentence_ids], float),
        "repetition": np.array([np.nan if t.repetition is None else t.repetition for t in data.takes], float),
        "name": np.array([t.name for t in data.takes], object),
        "split": np.array([t.split for t in data.takes], object),
        "duration_s": np.array([t.audio.duration_s for t in data.takes]),
        "audio_path": np.array([t.audio_path for t in data.takes], object),
        "sample_rate": np.array([t.audio.source_rate for t in data.takes], np.int64),
        "content_hash": np.array([t.content_hash for t in data.takes], object),
        "gaps_filled": np.array([t.gaps_filled for t in data.takes], np.int64)},
        select="INSERT INTO takes (id, session_id, sentence_id, repetition, name, split, duration_s, "
               "audio_path, sample_rate, content_hash, gaps_filled) SELECT id, session_id, "
               "CASE WHEN isnan(sentence_id) THEN NULL ELSE sentence_id::INTEGER END, "
               "CASE WHEN isnan(repetition) THEN NULL ELSE repetition::INTEGER END, name, split, duration_s, "
               "audio_path, sample_rate, content_hash, gaps_filled FROM {src}")
    write_labels(conn, take_ids, [phone_rows(t.phones, spec.phone_map) for t in data.takes], [t.words for t in data.takes],
                 sources=[getattr(t, "label_source", "textgrid") for t in data.takes])
    write_frames(conn, take_ids, feats.takes)
    write_units(conn, take_ids, feats.takes)
    invalidate_stats(conn)
    return session_id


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
            "label": np.array(cat(words_per_take, lambda w: w.label), object),
            "start_s": np.array(cat(words_per_take, lambda w: w.start_s), float),
            "end_s": np.array(cat(words_per_take, lambda w: w.end_s), float)})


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
    insert_arrays(conn, "fap_frames", _frames_of(take_ids, feats, "fap_t", "fap", FAP_COLUMNS),
                  select="INSERT INTO fap_frames SELECT take_id, frame, t_s, "
                         + ", ".join(f"CASE WHEN isnan({c}) THEN NULL ELSE {c} END" for c in FAP_COLUMNS)
                         + " FROM {src}")


def write_units(conn, take_ids: list[int], take_feats) -> None:
    """Units of ``take_ids``: one per phone, neighbours by SQL window functions, vectors in bulk."""
    from avdb.featurize.units import acoustic_vectors, edge_faps

    if not take_ids:
        return
    ph = fetch_arrays(conn, "SELECT take_id, idx, start_s, end_s FROM phones WHERE take_id IN ("
                      + ",".join(map(str, take_ids)) + ") ORDER BY take_id, idx")
    pieces = []
    for tid, tf in zip(take_ids, take_feats):
        m = ph["take_id"] == tid
        a = acoustic_vectors(tf.mfcc_t, tf.mfcc, ph["start_s"][m], ph["end_s"][m])
        f0, f1 = edge_faps(tf.fap_t, tf.fap, ph["start_s"][m], ph["end_s"][m])
        pieces.append(np.hstack([a, f0, f1]))
    vec = np.vstack(pieces)
    cols = {"take_id": ph["take_id"], "idx": ph["idx"]}
    cols.update({f"v{j}": vec[:, j] for j in range(vec.shape[1])})
    lst = lambda lo, hi: "[" + ", ".join(f"v.v{j}" for j in range(lo, hi)) + "]"  # noqa: E731
    first = next_id(conn, s.units)
    insert_arrays(conn, "units", cols, select=f"""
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
