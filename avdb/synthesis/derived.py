"""Derived statistics a command needs (a fitted guide model, the speaker model of ``--aligner
auto``, …), found where they are kept or computed now, by one rule (issue 29):

1. this process's memo of the store (:meth:`Store.memoised`);
2. the store's statistics (``stats_cache``, written by the writing commands);
3. the cache folder beside the store (``<store>.cache/``), where a reading command keeps what it
   had to compute, so the store file stays byte-identical;
4. computed now, then kept in the store (``writes``) or in the cache folder.

Values travel as JSON-able dicts (no pickle anywhere).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import TypeVar

import numpy as np

T = TypeVar("T")
LAYOUT_ERRORS = (KeyError, TypeError, ValueError, IndexError)   # a stored value of another layout


def decoded(stored: dict | None, from_json: Callable[[dict], T]) -> T | None:
    """``from_json(stored)``; None when nothing is stored or it has another layout (computed again)."""
    if stored is None:
        return None
    try:
        return from_json(stored)
    except LAYOUT_ERRORS:
        return None


def derived_in(conn, key: str, state: str, make: Callable[[], T], *, to_json: Callable[[T], dict],
               from_json: Callable[[dict], T]) -> T:
    """Step 2 and 4 of the rule on a writing command's open connection ``conn``: the store's
    statistic ``key`` of content ``state``, else ``make()`` kept there."""
    from avdb.store import stats

    value = decoded(stats.get(conn, key, state), from_json)
    if value is None:
        value = make()
        stats.put(conn, key, state, to_json(value))
    return value


def derived(store, key: str, state: str, make: Callable[[], T], *, writes: bool,
            to_json: Callable[[T], dict], from_json: Callable[[dict], T], memo: str = "",
            notes: list[str] | None = None) -> T:
    """The statistic ``key`` of content ``state`` (see the module doc). ``make`` computes it;
    ``to_json`` / ``from_json`` convert it; ``memo`` extends the process memo's key; a damaged
    cache file adds a line to ``notes`` and is computed again."""
    from avdb.store import stats
    from avdb.store.cache_io import load_arrays, save_arrays

    def load_or_make():
        with store.read() as duck:
            stored = stats.get(duck, key, state)
        if stored is None and not writes:
            cached = load_arrays(store.path, key, state, notes=notes)
            if cached is not None and "json" in cached:
                try:
                    stored = json.loads(cached["json"].tobytes().decode("utf-8"))
                except (UnicodeDecodeError, ValueError):
                    stored = None
        value = decoded(stored, from_json)
        if value is not None:
            return value
        value = make()
        if writes:
            with store.begin() as conn:
                stats.put(conn, key, state, to_json(value))
        else:
            blob = np.frombuffer(json.dumps(to_json(value)).encode("utf-8"), dtype=np.uint8)
            save_arrays(store.path, key, state, {"json": blob}, notes=notes)
        return value

    return store.memoised(key, f"{state}|{memo}", load_or_make)
