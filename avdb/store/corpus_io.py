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
    take_id = next_id(conn, s.takes)
    take_ids = []
    for take, tf in zip(data.takes, feats.takes):
        sentence_id = None
        if take.sentence:
            sentence_id = get_or_create(conn, s.sentences, "code", take.sentence, text=take.text)
        conn.execute(s.takes.insert().values(
            id=take_id, session_id=session_id, sentence_id=sentence_id, repetition=take.repetition,
            name=take.name, split=take.split, duration_s=take.audio.duration_s,
            audio_path=take.audio_path, sample_rate=take.audio.source_rate,
            content_hash=take.content_hash, gaps_filled=take.gaps_filled))
        write_labels(conn, take_id, phone_rows(take.phones), take.words)
        write_frames(conn, take_id, tf)
        take_ids.append(take_id)
        take_id += 1
    write_units(conn, take_ids, feats.takes)
    invalidate_stats(conn)
    return session_id


def write_labels(conn, take_id: int, rows, words) -> None:
    if rows:
        cols = list(zip(*rows))
        insert_arrays(conn, "phones", {
            "take_id": np.full(len(rows), take_id, np.int32), "idx": np.arange(len(rows), dtype=np.int32),
            "label": np.array(cols[0], dtype=object), "phone": np.array(cols[1], dtype=object),
            "phone_class": np.array(cols[2], dtype=object), "is_vowel": np.array(cols[3], dtype=bool),
            "start_s": np.array(cols[4], float), "end_s": np.array(cols[5], float)})
    if words:
        insert_arrays(conn, "words", {
            "take_id": np.full(len(words), take_id, np.int32), "idx": np.arange(len(words), dtype=np.int32),
            "label": np.array([w.label for w in words], dtype=object),
            "start_s": np.array([w.start_s for w in words]), "end_s": np.array([w.end_s for w in words])})


def write_frames(conn, take_id: int, tf) -> None:
    n = len(tf.mfcc_t)
    insert_arrays(conn, "mfcc_frames", {
        "take_id": np.full(n, take_id, np.int32), "frame": np.arange(n, dtype=np.int32), "t_s": tf.mfcc_t,
        **{c: tf.mfcc[:, j] for j, c in enumerate(MFCC_COLUMNS)}})
    n = len(tf.fap_t)
    insert_arrays(conn, "fap_frames", {
        "take_id": np.full(n, take_id, np.int32), "frame": np.arange(n, dtype=np.int32), "t_s": tf.fap_t,
        **{c: tf.fap[:, j] for j, c in enumerate(FAP_COLUMNS)}},
        select=f"INSERT INTO fap_frames SELECT take_id, frame, t_s, "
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
