"""Corpus bookkeeping in SQL: statistics (``avdb info``), splits (``avdb split``), removal."""

from __future__ import annotations

import sqlalchemy as sa

from avdb.errors import StoreError
from avdb.store import schema as s
from avdb.store.splits import assign_splits, invalidate_stats, paper_split, set_split, split_counts  # noqa: F401
from avdb.store.summary import corpus_info, labelling  # noqa: F401  (re-exported)


def sessions_of_takes(conn, takes: list[str] | None = None) -> list[dict]:
    """Session rows, all of them or those holding any of the named ``takes``."""
    q = sa.select(s.sessions).order_by(s.sessions.c.id)
    if takes:
        q = q.where(s.sessions.c.id.in_(sa.select(s.takes.c.session_id).where(s.takes.c.name.in_(takes))))
    return [dict(r) for r in conn.execute(q).mappings()]


def unknown_takes(conn, takes: list[str]) -> list[str]:
    """The names in ``takes`` that no take of the store has, in the order given."""
    known = {str(n) for n in conn.execute(sa.select(s.takes.c.name).where(s.takes.c.name.in_(takes))).scalars()}
    return [t for t in dict.fromkeys(takes) if t not in known]


def aligned_takes(conn, session_id: int) -> int:
    """How many of a session's phones avdb labelled itself (``phones.source = 'aligned'``)."""
    return int(conn.exec_driver_sql("SELECT count(*) FROM phones p JOIN takes t ON t.id = p.take_id "
                                    "WHERE t.session_id = ? AND p.source = 'aligned'", (session_id,)).scalar())


def take_names(conn, take_ids) -> dict[int, str]:
    """take id → take name, for the given ids."""
    ids = sorted({int(t) for t in take_ids})
    if not ids:
        return {}
    return {int(i): str(n) for i, n in conn.execute(sa.select(s.takes.c.id, s.takes.c.name)
                                                   .where(s.takes.c.id.in_(ids)))}



def remove_session(conn, name: str) -> int:
    from avdb.store.corpus_io import delete_session  # (numpy: not needed by info / split)

    row = conn.execute(sa.select(s.sessions.c.id).where(s.sessions.c.name == name)).first()
    if row is None:
        names = [r[0] for r in conn.execute(sa.select(s.sessions.c.name))]
        raise StoreError(f"no session {name!r}; there are: {', '.join(names) or 'none'}")
    n = delete_session(conn, int(row[0]))
    conn.exec_driver_sql("DELETE FROM speakers WHERE id NOT IN (SELECT speaker_id FROM sessions)")
    conn.exec_driver_sql("DELETE FROM sentences WHERE id NOT IN "
                         "(SELECT sentence_id FROM takes WHERE sentence_id IS NOT NULL)")
    return n
