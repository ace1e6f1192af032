"""Where the store is: ``--db``, else ``$AVDB_DB``, else ``./avdb.duckdb`` (no heavy imports)."""

from __future__ import annotations

import os
from pathlib import Path

DEFAULT_DB = "avdb.duckdb"


def db_path(path: str | os.PathLike | None) -> Path:
    """The store path: ``path``, else ``$AVDB_DB``, else ``./avdb.duckdb``."""
    return Path(path or os.environ.get("AVDB_DB") or DEFAULT_DB)
