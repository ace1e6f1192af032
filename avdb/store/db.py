"""Opening the store, schema version checks, and bulk numpy transfers through DuckDB.

Per-frame data never goes row by row: :func:`insert_arrays` registers a dict of numpy arrays
with DuckDB and inserts with one ``INSERT … SELECT``; :func:`fetch_arrays` reads columns back with
``fetchnumpy``. Both work inside the caller's SQLAlchemy transaction.
"""

from __future__ import annotations

import datetime as _dt
import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import duckdb

from avdb.errors import StoreBusy, StoreError
from avdb.store.location import DEFAULT_DB, db_path  # noqa: F401  (re-exported)
from avdb.store.migrations import LATEST, MIGRATIONS

if TYPE_CHECKING:
    import numpy as np
    import sqlalchemy as sa

# SQLAlchemy (0.2–0.3 s of imports and engine set-up) loads on the first begin()/connect(); a
# command that only reads (a cold ``avdb synth`` of one file) goes through :meth:`Store.read`.
LATEST_VERSION = LATEST

_BUSY = ("could not set lock on file", "conflicting lock is held")
_DAMAGE = ("corrupt database file", "could not read enough bytes", "checksum", "not a valid duckdb database",
           "serialization error", "internal error", "failed to read database header", "invalid block",
           "database file appears to be", "unexpected end of file")


def _reason(exc: BaseException) -> str:
    orig = getattr(exc, "orig", None) or exc
    lines = str(orig).strip().splitlines()
    return lines[0][:200] if lines else orig.__class__.__name__


def store_error(path: Path, exc: BaseException) -> StoreError | None:
    """The :class:`StoreError` a DuckDB failure on the store file means, or None if it is none of
    a held lock (:class:`StoreBusy`) or a damaged file."""
    text = _reason(exc)
    low = text.lower()
    if any(k in low for k in _BUSY):
        return StoreBusy(f"{path}: store is in use by another process — wait for it to finish "
                         "or close it, then try again")
    if "not a valid duckdb database" in low:
        return StoreError(f"{path}: not a DuckDB store file, or its header is damaged — pass the right "
                          "--db path, or restore the store from your backup copy")
    if any(k in low for k in _DAMAGE):
        return StoreError(f"{path}: the store file is damaged ({text}) — restore it from your backup "
                          "copy, or move it aside and run `avdb init` and `avdb import` again")
    return None


class Store:
    """An open store: a SQLAlchemy engine on one DuckDB file (created on first use)."""

    def __init__(self, path: Path, engine: sa.Engine | None = None, *, read_only=None):
        self.path = path
        self._engine = engine
        self._read_only = read_only           # a read-only DuckDB connection kept for read()
        self._memo: dict[str, tuple[str, object]] = {}   # see memoised()

    def memoised(self, key: str, state: str, make):
        """``make()`` once per ``key`` and content ``state`` in this process (a model fitted from
        this store: every point of ``avdb tune`` reuses it); a new state of ``key`` replaces the old.
        Never a substitute for the store's statistics cache, which ``make`` may read and fill."""
        held = self._memo.get(key)
        if held is None or held[0] != state:
            self._memo[key] = held = (state, make())
        return held[1]

    @property
    def engine(self) -> sa.Engine:
        if self._engine is None:
            self._drop_read_only()            # DuckDB allows one configuration per file and process
            self._engine = _engine(self.path)
        return self._engine

    def _drop_read_only(self) -> None:
        if self._read_only is not None:
            self._read_only.close()
            self._read_only = None

    @contextmanager
    def read(self):
        """A plain DuckDB connection for reading (no SQLAlchemy): the engine's own connection once
        there is an engine, else a cursor on the store's one read-only connection (opened once:
        each open costs ≈ 20 ms of a cold synth's budget)."""
        if self._engine is not None:
            with self.engine.connect() as conn:
                yield raw(conn)
            return
        if self._read_only is None:
            self._read_only = _read_only(self.path)
        if self._read_only is None:           # held by a writer, or unreadable: the engine says why
            with self.engine.connect() as conn:
                yield raw(conn)
            return
        cur = self._read_only.cursor()
        try:
            yield cur
        finally:
            cur.close()

    @contextmanager
    def write(self):
        """A plain DuckDB connection in one transaction (no SQLAlchemy, for quick commands such as
        ``avdb split``): committed on success, rolled back on any exception."""
        import duckdb

        self._drop_read_only()
        if self._engine is not None:
            with self.begin() as conn:
                yield raw(conn)
            return
        with self._store_errors(with_engine=False):
            con = duckdb.connect(str(self.path),
                                 config={"memory_limit": os.environ.get("AVDB_DUCKDB_MEMORY", DEFAULT_MEMORY_LIMIT)})
        try:
            con.begin()
            yield con
            con.commit()
        except BaseException:
            con.rollback()
            raise
        finally:
            con.close()

    @contextmanager
    def begin(self) -> Iterator[sa.Connection]:
        """One transaction: committed on success, rolled back on any exception.

        A damaged file or a held lock found on the way is a :class:`StoreError`."""
        with self._store_errors(), self.engine.begin() as conn:
            yield conn

    @contextmanager
    def connect(self) -> Iterator[sa.Connection]:
        with self._store_errors(), self.engine.connect() as conn:
            yield conn

    @contextmanager
    def _store_errors(self, with_engine: bool = True) -> Iterator[None]:
        """DuckDB failures that mean a damaged file or a held lock become one :class:`StoreError`."""
        errors: tuple = (duckdb.Error,)
        if with_engine:                      # plain DuckDB work (``write``) needs no SQLAlchemy
            import sqlalchemy as sa

            errors += (sa.exc.DBAPIError,)
        try:
            yield
        except errors as exc:
            err = store_error(self.path, exc)
            if err is None:
                raise
            raise err from None

    def close(self) -> None:
        self._drop_read_only()
        if self._engine is not None:
            self._engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


DEFAULT_MEMORY_LIMIT = "512MB"


def _read_only(path: Path):
    """A read-only DuckDB connection (same buffer-pool cap), or None when DuckDB refuses one."""
    import duckdb

    try:
        return duckdb.connect(str(path), read_only=True,
                              config={"memory_limit": os.environ.get("AVDB_DUCKDB_MEMORY", DEFAULT_MEMORY_LIMIT)})
    except duckdb.Error:
        return None


def _engine(path: Path) -> sa.Engine:
    """One DuckDB file. Its buffer pool is capped (``$AVDB_DUCKDB_MEMORY``, default 512MB) so that a
    many-hour store does not keep its whole file cached in the process (the bench's RSS target)."""
    import sqlalchemy as sa

    if path.exists() and not path.is_file():
        raise StoreError(f"{path}: is not a file — pass the store file with --db")
    limit = os.environ.get("AVDB_DUCKDB_MEMORY", DEFAULT_MEMORY_LIMIT)
    engine = sa.create_engine(f"duckdb:///{path}", poolclass=sa.pool.SingletonThreadPool,
                              connect_args={"config": {"memory_limit": limit}})
    try:
        with engine.connect() as conn:
            conn.exec_driver_sql("SELECT 1")
            _check_length(path, conn)
    except StoreError:
        engine.dispose()
        raise
    except Exception as exc:  # duckdb raises IOException for a held lock, Error for a bad file
        engine.dispose()
        err = store_error(path, exc)
        if err is not None:
            raise err from None
        raise StoreError(f"{path}: cannot open the store ({_reason(exc)})") from None
    return engine


def _whole(path: Path, row) -> bool:
    """Whether the file holds every block ``PRAGMA database_size`` (``row``) says is used."""
    if not path.exists() or Path(f"{path}.wal").exists():   # blocks of a pending WAL are not on disk yet
        return True
    block_size, used_blocks = int(row[2]), int(row[4])   # (free blocks at the end are cut off)
    return path.stat().st_size >= block_size * used_blocks


def _check_length(path: Path, conn: sa.Connection) -> None:
    """A file shorter than the blocks its header lists was truncated (a copy cut short)."""
    row = conn.exec_driver_sql("PRAGMA database_size").first()
    assert row is not None                  # the pragma returns one row
    if not _whole(path, row):
        block_size, used_blocks = int(row[2]), int(row[4])
        size = path.stat().st_size
        raise StoreError(f"{path}: the store file is damaged (truncated: {size} bytes, but {used_blocks} "
                         f"blocks of {block_size} bytes hold data) — restore it from your backup "
                         "copy, or move it aside and run `avdb init` and `avdb import` again")


def init_store(path: str | os.PathLike | None = None) -> Store:
    """Create the store (idempotent) and bring its schema up to date.

    Refuses a store of a newer avdb and a DuckDB file that holds other tables (not an avdb store)."""
    import sqlalchemy as sa

    from avdb.store import schema

    p = db_path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    store = Store(p, _engine(p))
    try:
        with store.begin() as conn:
            insp = sa.inspect(conn)
            if not insp.has_table("schema_version"):
                foreign = sorted(set(insp.get_table_names()) | set(insp.get_view_names()))
                if foreign:
                    shown = ", ".join(foreign[:5]) + (", …" if len(foreign) > 5 else "")
                    raise StoreError(f"{p}: a DuckDB file that is not an avdb store (it holds {shown}) — "
                                     "pass another --db path; avdb only writes into its own or empty files")
                schema.metadata.create_all(conn)
                conn.execute(schema.schema_version.insert().values(
                    version=schema.SCHEMA_VERSION, migration="initial", applied_at=_now()))
            else:
                _refuse_newer(p, current_version(conn))
        migrate(store)
    except BaseException:
        store.close()
        raise
    return store


def _refuse_newer(p: Path, version: int) -> None:
    from avdb.store import schema

    if version > schema.SCHEMA_VERSION:
        raise StoreError(
            f"{p}: store schema version {version} is newer than this avdb "
            f"({schema.SCHEMA_VERSION}) — upgrade avdb")


def open_store(path: str | os.PathLike | None = None) -> Store:
    """Open an existing store; says what to do when there is none or it is too old/new."""
    p = db_path(path)
    if not p.exists():
        raise StoreError(f"{p}: no store here — run `avdb init --db {p}` or pass --db / AVDB_DB")
    con = _read_only(p)
    if con is not None:                      # the fast check: an up-to-date store needs no engine
        try:
            version = int(con.execute("SELECT max(version) FROM schema_version").fetchone()[0] or 0)
            whole = _whole(p, con.execute("PRAGMA database_size").fetchone())
        except Exception:                    # no such table, or not a DuckDB file: said below
            version, whole = None, False
        if version == LATEST_VERSION and whole:
            return Store(p, read_only=con)   # kept for Store.read()
        con.close()
    import sqlalchemy as sa

    from avdb.store import schema

    store = Store(p, _engine(p))
    try:
        with store.connect() as conn:
            if not sa.inspect(conn).has_table("schema_version"):
                raise StoreError(f"{p}: not an avdb store (no schema_version table)")
            version = current_version(conn)
        _refuse_newer(p, version)
        if version < schema.SCHEMA_VERSION:
            migrate(store)
    except BaseException:
        store.close()
        raise
    return store


def current_version(conn: sa.Connection) -> int:
    return int(conn.exec_driver_sql("SELECT max(version) FROM schema_version").scalar() or 0)


def migrate(store: Store, migrations=None) -> int:
    """Apply pending migrations in order, each in its own transaction; returns the version."""
    import sqlalchemy as sa

    from avdb.store import schema

    migrations = MIGRATIONS if migrations is None else migrations
    with store.connect() as conn:
        version = current_version(conn)
    for target, name, statements in migrations:
        if target <= version:
            continue
        try:
            with store.begin() as conn:
                for sql in statements:
                    conn.exec_driver_sql(sql)
                conn.execute(schema.schema_version.insert().values(
                    version=target, migration=name, applied_at=_now()))
        except sa.exc.DBAPIError as exc:
            first = str(getattr(exc, "orig", exc)).splitlines()[0]
            raise StoreError(f"{store.path}: migration {name!r} (to version {target}) failed and was rolled back; "
                             f"the store stays at version {version} ({first}) — keep this avdb's release "
                             "for it, or restore the backup") from None
        version = target
    return version


def _now() -> _dt.datetime:
    return _dt.datetime.now().replace(microsecond=0)


def duck(conn):
    """The one connection adaptor: the DuckDB connection of ``conn``, which is either a plain
    DuckDB connection (:meth:`Store.read` / :meth:`Store.write`, returned as it is) or a SQLAlchemy
    connection of the store (its DuckDB connection, inside the caller's transaction)."""
    return raw(conn) if hasattr(conn, "exec_driver_sql") else conn


def raw(conn: sa.Connection):
    """The DuckDB connection under a SQLAlchemy connection (same transaction).

    SQLAlchemy may leave a partly fetched result on it; ``complete()`` finishes that so that
    the connection accepts ``register`` and new statements.
    """
    duck = conn.connection.dbapi_connection
    assert duck is not None                 # an open connection of the store's engine
    duck.complete()
    return duck


def insert_arrays(conn: sa.Connection, table: str, columns: dict[str, np.ndarray],
                  statement: str | None = None) -> int:
    """Bulk-insert equal-length 1-D arrays into ``table`` (columns by name).

    The one NaN → NULL path of the store: by default every floating column's NaN is inserted as
    NULL (integer target columns take such a float column too: DuckDB casts on insert). Infinite
    values are refused (:class:`StoreError`): validation must have stopped them before.
    ``statement`` may instead give a whole ``INSERT … SELECT`` over the registered relation
    ``{src}`` (for expressions, e.g. building list columns); it then sees the arrays as they are.
    """
    import numpy as np  # lazy: `avdb info` / `split` need no numpy (0.1 s of a 0.5 s budget)

    n = len(next(iter(columns.values()))) if columns else 0
    if n == 0:
        return 0
    arrays = {k: np.ascontiguousarray(v) for k, v in columns.items()}
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"insert into {table}: columns of unequal length {lengths}")
    for k, v in arrays.items():
        if v.dtype.kind == "f" and np.isinf(v).any():
            raise StoreError(f"refusing to write infinite values into {table}.{k} (a validation gap: "
                             "please report it with the input that caused it)")
    name = f"avdb_src_{uuid.uuid4().hex}"     # unique per call: no module state, nothing to collide
    duck = raw(conn)
    duck.register(name, arrays)
    failed = False
    try:
        if statement is None:
            cols = ", ".join(f'"{c}"' for c in arrays)
            values = ", ".join(f'CASE WHEN isnan("{c}") THEN NULL ELSE "{c}" END' if v.dtype.kind == "f"
                               else f'"{c}"' for c, v in arrays.items())
            duck.execute(f'INSERT INTO {table} ({cols}) SELECT {values} FROM {name}')
        else:
            duck.execute(statement.replace("{src}", name))
    except BaseException:
        failed = True
        raise
    finally:
        try:
            duck.unregister(name)
        except duckdb.Error:
            if not failed:    # after a failed insert the transaction is aborted: the cause matters
                raise
    return n


def fetch_arrays(conn, sql: str, params: list | tuple = ()) -> dict[str, np.ndarray]:
    """Run ``sql`` and return its columns as numpy arrays (NULL → NaN for float columns); ``conn``
    is either connection kind (:func:`duck`).

    NULLs are filled in place, so a column is never held twice (memory matters at 8 hours)."""
    import numpy as np

    res = duck(conn).execute(sql, list(params)).fetchnumpy()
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
                v = np.ma.filled(v.astype(float), np.nan)
        res[k] = np.asarray(v)
    return res


def next_id(conn: sa.Connection, table: sa.Table) -> int:
    import sqlalchemy as sa

    return int(conn.execute(sa.select(sa.func.coalesce(sa.func.max(table.c.id), 0))).scalar_one()) + 1
