"""``avdb sql``: one read-only query of the store, straight through DuckDB (no SQLAlchemy, so it
starts fast). The tables are public (DESIGN.md §2).

The query reads the store and nothing else. That is DuckDB's own lock, not a filter on the SQL
text: the file is opened read-only with external access off (no COPY, ATTACH, EXPORT, read_csv,
glob, INSTALL or LOAD), no automatic install or load of extensions, and the configuration locked
so that no ``SET`` can undo it. DuckDB's parser counts the statements: exactly one is run.
"""

from __future__ import annotations

import os

from avdb.errors import AvdbError, StoreError

LOCKED = {"enable_external_access": False, "autoinstall_known_extensions": False,
          "autoload_known_extensions": False, "lock_configuration": True}


def read_only_query(path: str | os.PathLike | None, sql: str) -> tuple[list[str], list[tuple]]:
    """Run the one statement ``sql`` on the store at ``path``; (column names, rows).

    Raises AvdbError for empty SQL or more than one statement, StoreError when DuckDB refuses
    (a write, a file outside the store, a syntax error)."""
    import duckdb

    from avdb.store.db import DEFAULT_MEMORY_LIMIT
    from avdb.store.location import db_path

    p = db_path(path)
    if not p.is_file():
        raise StoreError(f"{p}: no store here — run `avdb init --db {p}` or pass --db / AVDB_DB")
    config: dict[str, str | bool | int | float | list[str]] = {"memory_limit": os.environ.get("AVDB_DUCKDB_MEMORY", DEFAULT_MEMORY_LIMIT), **LOCKED}
    try:
        con = duckdb.connect(str(p), read_only=True, config=config)
    except duckdb.Error as exc:
        raise StoreError(f"{p}: cannot open the store read-only ({str(exc).splitlines()[0]})") from None
    try:
        try:
            statements = con.extract_statements(sql)
        except duckdb.Error as exc:
            raise StoreError(f"query failed: {str(exc).splitlines()[0]}") from None
        if not statements:
            raise AvdbError("avdb sql: the query is empty — give one SQL statement, e.g. "
                            "\"SELECT count(*) FROM takes\"")
        if len(statements) > 1:
            raise AvdbError(f"avdb sql runs one statement; the query holds {len(statements)} — "
                            "run them one at a time")
        cur = con.execute(statements[0])
        if cur.description is None:
            return [], []
        return [d[0] for d in cur.description], cur.fetchall()
    except duckdb.Error as exc:
        first = str(exc).splitlines()[0]
        low = first.lower()
        if "read-only" in low or "read only" in low:
            raise StoreError(f"avdb sql is read-only: {first}") from None
        if "disabled by configuration" in low or "disabled through configuration" in low \
                or "configuration has been locked" in low:
            raise StoreError(f"avdb sql is read-only and reads only the store: {first}") from None
        raise StoreError(f"query failed: {first}") from None
    finally:
        con.close()
