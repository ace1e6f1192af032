"""Opening the store, schema version checks, and bulk numpy transfers through DuckDB.

Per-frame data never goes row by row: :func:`insert_arrays` registers a dict of numpy arrays
with DuckDB and inserts with one ``INSERT … SELECT``; :func:`fetch_arrays` reads columns back with
``fetchnumpy``. Both work inside the caller's SQLAlchemy transaction.
"""

from __future__ import annotations

import datetime as _dt
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
import sqlalchemy as sa

from avdb.errors import StoreBusy, StoreError
from avdb.store import schema
from avdb.store.location import DEFAULT_DB, db_path  # noqa: F401  (re-exported)
from avdb.store.migrations import MIGRATIONS


class Store:
    """An open store: a SQLAlchemy engine on one DuckDB file."""

    def __init__(self, path: Path, engine: sa.Engine):
        self.path = path
        self.engine = engine

    @contextmanager
    def begin(self) -> Iterator[sa.Connection]:
        """One transaction: committed on success, rolled back on any exception."""
        with self.engine.begin() as conn:
            yield conn

    @contextmanager
    def connect(self) -> Iterator[sa.Connection]:
        with self.engine.connect() as conn:
            yield conn

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


DEFAULT_MEMORY_LIMIT = "512MB"


def _engine(path: Path) -> sa.Engine:
    """One DuckDB file. Its buffer pool is capped (``$AVDB_DUCKDB_MEMORY``, default 512MB) so that a
    many-hour store does not keep its whole file cached in the process (the bench's RSS target)."""
    limit = os.environ.get("AVDB_DUCKDB_MEMORY", DEFAULT_MEMORY_LIMIT)
    engine = sa.create_engine(f"duckdb:///{path}", poolclass=sa.pool.SingletonThreadPool,
                              connect_args={"config": {"memory_limit": limit}})
    try:
        with engine.connect() as conn:
            conn.exec_driver_sql("SELECT 1")
    except Exception as exc:  # duckdb raises IOException for a held lock
        text = str(exc)
        if "lock" in text.lower():
            raise StoreBusy(
                f"{path}: store is in use by another process — wait for it to finish "
                "or close it, then try again"
            ) from None
        raise StoreError(f"{path}: cannot open the store ({text.splitlines()[0]})") from None
    return engine


def init_store(path: str | os.PathLike | None = None) -> Store:
    """Create the store (idempotent) and bring its schema up to date."""
    p = db_path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    store = Store(p, _engine(p))
    with store.begin() as conn:
        insp = sa.inspect(conn)
        if not insp.has_table("schema_version"):
            schema.metadata.create_all(conn)
            conn.execute(schema.schema_version.insert().values(
                version=schema.SCHEMA_VERSION, migration="initial", applied_at=_now()))
    migrate(store)
    return store


def open_store(path: str | os.PathLike | None = None) -> Store:
    """Open an existing store; says what to do when there is none or it is too old/new."""
    p = db_path(path)
    if not p.exists():
        raise StoreError(f"{p}: no store here — run `avdb init --db {p}` or pass --db / AVDB_DB")
    store = Store(p, _engine(p))
    with store.connect() as conn:
        if not sa.inspect(conn).has_table("schema_version"):
            raise StoreError(f"{p}: not an avdb store (no schema_version table)")
        version = current_version(conn)
    if version > schema.SCHEMA_VERSION:
        raise StoreError(
            f"{p}: store schema version {version} is newer than this avdb "
            f"({schema.SCHEMA_VERSION}) — upgrade avdb")
    if version < schema.SCHEMA_VERSION:
        migrate(store)
    return store


def current_version(conn: sa.Connection) -> int:
    return int(conn.exec_driver_sql("SELECT max(version) FROM schema_version").scalar() or 0)


def migrate(store: Store, migrations=None) -> int:
    """Apply pending migrations in order, each in its own transaction; returns the version."""
    migrations = MIGRATIONS if migrations is None else migrations
    with store.connect() as conn:
        version = current_version(conn)
    for target, name, statements in migrations:
        if target <= version:
            continue
        with store.begin() as conn:
            for sql in statements:
                conn.exec_driver_sql(sql)
            conn.execute(schema.schema_version.insert().values(
                version=target, migration=name, applied_at=_now()))
        version = target
    return version


def _now() -> _dt.datetime:
    return _dt.datetime.now().replace(microsecond=0)


def raw(conn: sa.Connection):
    """The DuckDB connection under a SQLAlchemy connection (same transaction).

    SQLAlchemy may leave a partly fetched result on it; ``complete()`` finishes that so that
    the connection accepts ``register`` and new statements.
    """
    duck = conn.connection.dbapi_connection
    duck.complete()
    return duck


_counter = [0]


def insert_arrays(conn: sa.Connection, table: str, columns: dict[str, np.ndarray],
                  select: str | None = None) -> int:
    """Bulk-insert equal-length 1-D arrays into ``table`` (columns by name).

    ``select`` may give the SELECT list over the registered relation ``src`` (for expressions,
    e.g. building list columns); by default the columns are inserted as they are.
    """
    n = len(next(iter(columns.values()))) if columns else 0
    if n == 0:
        return 0
    _counter[0] += 1
    name = f"avdb_src_{_counter[0]}"
    duck = raw(conn)
    duck.register(name, {k: np.ascontiguousarray(v) for k, v in columns.items()})
    try:
        cols = ", ".join(f'"{c}"' for c in columns) if select is None else None
        if select is None:
            duck.execute(f'INSERT INTO {table} ({cols}) SELECT {cols} FROM {name}')
        else:
            duck.execute(select.replace("{src}", name))
    finally:
        duck.unregister(name)
    return n


def fetch_arrays(conn: sa.Connection, sql: str, params: list | tuple = ()) -> dict[str, np.ndarray]:
    """Run ``sql`` and return its columns as numpy arrays (NULL → NaN for float columns).

    NULLs are filled in place, so a column is never held twice (memory matters at 8 hours)."""
    res = raw(conn).execute(sql, list(params)).fetchnumpy()
    for k in list(res):
        v = res[k]
        if isinstance(v, np.ma.MaskedArray):
            mask = np.ma.getmaskarray(v) if v.mask is not np.ma.nomask else None
            data = v.data
            if mask is None or not mask.any():
                v = data
            elif data.dtype.kind == "f":
                data = np.array(data, copy=not data.flags.writeable)
                data[mask] = np.nan
                v = data
            else:
                v = v.astype(float).filled(np.nan)
        res[k] = np.asarray(v)
    return res


def next_id(conn: sa.Connection, table: sa.Table) -> int:
    return int(conn.execute(sa.select(sa.func.coalesce(sa.func.max(table.c.id), 0))).scalar()) + 1
