"""Per-store calibration of the ARKit mapping: each FAP's 1st and 99th percentile over the
training frames, kept in ``stats_cache`` like the cost medians (recomputed when the split or the
features change)."""

from __future__ import annotations

import sqlalchemy as sa

from avdb.config import FAP_COLUMNS
from avdb.errors import StoreError
from avdb.store import stats
from avdb.store.units_io import training_state

KEY = "arkit_calibration"


def fap_percentiles(conn: sa.Connection, *, lo: float = 0.01, hi: float = 0.99) -> dict[str, list[float | None]]:
    """``{"fap3": [p1, p99], …}`` FAPU over the training takes' frames (None: not captured)."""
    cols = ", ".join(f"quantile_cont({c}, {lo}), quantile_cont({c}, {hi})" for c in FAP_COLUMNS)
    row = conn.exec_driver_sql(f"SELECT count(*), {cols} FROM fap_frames f JOIN takes t ON t.id = f.take_id "
                               "WHERE t.split = 'train'").first()
    if not row or not row[0]:
        raise StoreError("the store has no training frames to calibrate the ARKit mapping on — "
                         "import sessions and run `avdb split` first")
    vals = list(row)[1:]
    return {c: [None if vals[2 * j] is None else round(float(vals[2 * j]), 4),
                None if vals[2 * j + 1] is None else round(float(vals[2 * j + 1]), 4)]
            for j, c in enumerate(FAP_COLUMNS)}


def arkit_calibration(store) -> dict[str, list[float | None]]:
    """The store's calibration, from the cache or computed (and cached) now."""
    with store.connect() as conn:
        state = training_state(conn)
        cal = stats.get(conn, KEY, state)
    if cal is not None:
        return cal
    with store.begin() as conn:
        cal = fap_percentiles(conn)
        stats.put(conn, KEY, state, cal)
    return cal
