"""``avdb sql``: a read-only query of the store, straight through DuckDB (no SQLAlchemy, so it
starts fast). The tables are public (DESIGN.md §2)."""

from __future__ import annotations

import os

from avdb.errors import StoreError


def read_only_query(path: str | os.PathLike | None, sql: str) -> tuple[list[str], list[tuple]]:
    """Run ``sql`` on the store at ``path`` opened read-only; (column names, rows).

    Statements that would write are refused by DuckDB itself (the file is opened read-only)."""
    import duckdb

    from avdb.store.location import db_path

    p = db_path(path)
    if not p.is_file():
        raise StoreError(f"{p}: no store here — run `avdb init --db {p}` or pass --db / AVDB_DB")
    try:
        con = duckdb.connect(str(p), read_only=True)
    except duckdb.Error as exc:
        raise StoreError(f"{p}: cannot open the store read-only ({str(exc).splitlines()[0]})") from None
    try:
        cur = con.execute(sql)
        if cur.description is None:
            return [], []
        return [d[0] for d in cur.description], cur.fetchall()
    except duckdb.Error as exc:
        first = str(exc).splitlines()[0]
        if "read-only" in first.lower():
            raise StoreError(f"avdb sql is read-only: {first}") from None
        raise StoreError(f"query failed: {first}") from None
    finally:
        con.close()
