"""The DuckDB store: schema (one place), opening/migrating, bulk numpy I/O, and the queries
that load corpus data as numpy arrays for the layers above.

Attributes load lazily, so that ``avdb.store.query`` (``avdb sql``) starts without SQLAlchemy.
"""

from __future__ import annotations

import importlib

__all__ = ["Store", "fetch_arrays", "init_store", "insert_arrays", "open_store"]


def __getattr__(name: str):
    if name in __all__:
        return getattr(importlib.import_module("avdb.store.db"), name)
    raise AttributeError(f"module 'avdb.store' has no attribute {name!r}")
