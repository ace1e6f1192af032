"""The DuckDB store: schema (one place), opening/migrating, bulk frame I/O, and the queries
that load corpus data as numpy arrays for the layers above."""

from avdb.store.db import Store, fetch_arrays, init_store, insert_arrays, open_store  # noqa: F401

__all__ = ["Store", "fetch_arrays", "init_store", "insert_arrays", "open_store"]
