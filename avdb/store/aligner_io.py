"""The trained phone aligners (``aligner_models``: ``avdb train-aligner``), the model as an npz blob."""

from __future__ import annotations

import datetime as _dt

from avdb.store.db import duck


def put_aligner(conn, name: str, *, config_json: str, summary_json: str, model: bytes) -> None:
    """Store aligner ``name``, replacing one of that name."""
    from avdb.store import schema as s

    conn.execute(s.aligner_models.delete().where(s.aligner_models.c.name == name))
    conn.execute(s.aligner_models.insert().values(
        name=name, created_at=_dt.datetime.now().replace(microsecond=0), config_json=config_json,
        summary_json=summary_json, model=model))


def aligner_blob(conn, name: str) -> bytes | None:
    """The stored model of aligner ``name`` (npz bytes), or None. Either connection kind: a plain
    DuckDB read keeps a cold ``avdb synth`` free of SQLAlchemy."""
    row = duck(conn).execute("SELECT model FROM aligner_models WHERE name = ?", [name]).fetchone()
    return None if row is None else bytes(row[0])


def first_aligner(conn) -> dict | None:
    """One stored aligner's whole row (name, created_at, config_json, summary_json, model), or None."""
    from avdb.store import schema as s

    row = conn.execute(s.aligner_models.select().order_by(s.aligner_models.c.name)).mappings().first()
    return None if row is None else dict(row)


def replace_aligners(conn, row: dict) -> None:
    """Make ``row`` (from :func:`first_aligner`, maybe of another store) the store's only aligner."""
    from avdb.store import schema as s

    conn.execute(s.aligner_models.delete())
    conn.execute(s.aligner_models.insert().values(**row))
