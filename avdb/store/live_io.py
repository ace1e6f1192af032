"""Reads of ``avdb stream``'s measurements (``avdb.live.measure``): a split's takes with their audio
and recorded FAP frames, and the training audio a stream's cepstral mean may start from."""

from __future__ import annotations

import numpy as np

from avdb.config import FAP_COLUMNS
from avdb.store.db import fetch_arrays


def split_takes(conn, split: str) -> list[dict]:
    """The takes of ``split`` in id order: id, name, audio path, duration (s)."""
    d = fetch_arrays(conn, "SELECT id, name, audio_path, duration_s FROM takes WHERE split = ? ORDER BY id", (split,))
    return [{"id": int(i), "name": str(n), "audio_path": str(p), "duration_s": float(s)}
            for i, n, p, s in zip(d["id"], d["name"], d["audio_path"], d["duration_s"])]


def recorded_faps(conn, split: str) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """take id → (frame times [n] s, recorded FAPs [n, 15] FAPU, NaN where not captured) of ``split``."""
    d = fetch_arrays(conn, f"SELECT f.take_id, f.t_s, {', '.join('f.' + c for c in FAP_COLUMNS)} FROM fap_frames f "
                     "JOIN takes t ON t.id = f.take_id WHERE t.split = ? ORDER BY f.take_id, f.frame", (split,))
    if not len(d["take_id"]):
        return {}
    mat = np.column_stack([np.asarray(d[c], dtype=np.float64) for c in FAP_COLUMNS])
    take = d["take_id"].astype(np.int64)
    starts = np.r_[0, np.flatnonzero(np.diff(take)) + 1]
    ends = np.r_[starts[1:], len(take)]
    return {int(take[a]): (np.asarray(d["t_s"][a:b], np.float64), mat[a:b]) for a, b in zip(starts, ends)}


def training_audio(duck, limit: int = 12) -> list[str]:
    """Audio paths of up to ``limit`` training takes (spread over the split by id), on a plain DuckDB connection."""
    rows = duck.execute("SELECT audio_path FROM (SELECT audio_path, row_number() OVER (ORDER BY id) AS k, "
                        "count(*) OVER () AS n FROM takes WHERE split = 'train') "
                        "WHERE (k - 1) % greatest(1, n // ?) = 0 ORDER BY k LIMIT ?", [limit, limit]).fetchall()
    return [str(r[0]) for r in rows]


LIVE_SWEEP_KEY = "live_sweep"     # the stored look-ahead sweep of ``python -m avdb.live.measure sweep``


def save_sweep(conn, sweep: dict) -> None:
    """Keep a look-ahead sweep (:func:`avdb.live.measure.split_quality`'s result, JSON-able) in the
    store's statistics for the report, tied to the training split it was measured on (a new split
    or new features forget it, as every derived statistic)."""
    from avdb.store import stats
    from avdb.store.units_io import training_state

    stats.put(conn, LIVE_SWEEP_KEY, training_state(conn), sweep)


def stored_sweep(conn) -> dict | None:
    """The look-ahead sweep :func:`save_sweep` kept, if it was measured on the current training split."""
    from avdb.store import stats
    from avdb.store.units_io import training_state

    return stats.get(conn, LIVE_SWEEP_KEY, training_state(conn))
