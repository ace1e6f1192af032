"""Derived statistics of the training data (cost medians, the phone_window guide's model, the ARKit
calibration, speaker models …), kept in ``stats_cache`` keyed by the content state they were
computed on: :func:`get`, :func:`put`, :func:`invalidate`.

Only the writing commands (import, split, featurize, tune, evaluate, a split synthesis) store them.
A read-only command (``synth`` of files, ``info``, ``sql``, ``report``, ``export``) that finds one
missing computes it in memory or keeps it in the cache folder (``avdb/store/cache_io.py``), so the
store file stays byte-identical (issue 29).

Every function takes either connection kind (see :func:`avdb.store.db.duck`).
"""

from __future__ import annotations

import json

from avdb.store.db import duck


def get(conn, key: str, state: str):
    """The statistic ``key`` if it was computed for ``state`` (a content fingerprint), else None."""
    row = duck(conn).execute("SELECT state, value_json FROM stats_cache WHERE key = ?", [key]).fetchone()
    return json.loads(row[1]) if row and row[0] == state else None


def put(conn, key: str, state: str, value) -> None:
    """Store ``value`` (JSON-able) as statistic ``key`` of ``state``, replacing an older one."""
    d = duck(conn)
    d.execute("DELETE FROM stats_cache WHERE key = ?", [key])
    d.execute("INSERT INTO stats_cache (key, state, value_json) VALUES (?, ?, ?)", [key, state, json.dumps(value)])


def invalidate(conn) -> None:
    """Forget every derived statistic: the splits or the features changed."""
    duck(conn).execute("DELETE FROM stats_cache")
