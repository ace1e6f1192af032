"""The queries behind the ARKit calibration (:mod:`avdb.retarget.calibration` computes it from
what these return; :mod:`avdb.calibration` decides when): the training frames, the FAPU they are
measured in, and the stored calibration in ``stats_cache``."""

from __future__ import annotations

import numpy as np

from avdb.config import FAP_COLUMNS
from avdb.phones import PHONE_CLASSES
from avdb.store import stats
from avdb.store.db import fetch_arrays
from avdb.store.units_io import training_state

CALIBRATION_KEY = "arkit_calibration_v2"     # a calibration of avdb's first layout is never read back


def training_faps(conn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(FAPs [n, 15] FAPU in ``FAP_COLUMNS`` order, NaN where not captured; MNS [n_takes] and
    MW [n_takes] mm per FAPU of each training take's session, NaN where unknown)."""
    f = fetch_arrays(conn, f"SELECT {', '.join('f.' + c for c in FAP_COLUMNS)} FROM fap_frames f "
                     "JOIN takes t ON t.id = f.take_id WHERE t.split = 'train' ORDER BY f.take_id, f.frame")
    F = np.column_stack([np.asarray(f[c], float) for c in FAP_COLUMNS]) if len(f[FAP_COLUMNS[0]]) \
        else np.zeros((0, len(FAP_COLUMNS)))
    u = fetch_arrays(conn, "SELECT s.fapu_mns AS mns, s.fapu_mw AS mw FROM takes t "
                     "JOIN sessions s ON s.id = t.session_id WHERE t.split = 'train' ORDER BY t.id")
    return F, np.asarray(u["mns"], float), np.asarray(u["mw"], float)


def release_faps(conn) -> np.ndarray:
    """[m, 15] FAPU: the training frame at (or just before) each bilabial release, the end of a
    p, b or m that no other bilabial follows (the lips part there)."""
    bil = ", ".join(f"'{p}'" for p in PHONE_CLASSES["bilabial"])
    f = fetch_arrays(conn, f"""
        WITH ph AS (
            SELECT p.take_id, p.phone, p.end_s,
                   lead(p.phone) OVER (PARTITION BY p.take_id ORDER BY p.idx) AS next_phone
            FROM phones p JOIN takes t ON t.id = p.take_id WHERE t.split = 'train'),
        releases AS (
            SELECT take_id, end_s FROM ph
            WHERE phone IN ({bil}) AND (next_phone IS NULL OR next_phone NOT IN ({bil})))
        SELECT {', '.join('f.' + c for c in FAP_COLUMNS)}
        FROM releases r ASOF JOIN fap_frames f ON r.take_id = f.take_id AND r.end_s >= f.t_s
        ORDER BY r.take_id, r.end_s""")
    if not len(f[FAP_COLUMNS[0]]):
        return np.zeros((0, len(FAP_COLUMNS)))
    return np.column_stack([np.asarray(f[c], float) for c in FAP_COLUMNS])


def calibration_state(conn) -> str:
    """The content fingerprint a stored calibration belongs to (the training split's units)."""
    return training_state(conn)


def stored_calibration(conn, state: str | None = None):
    """The stored calibration of the current training split, or None."""
    return stats.get(conn, CALIBRATION_KEY, state or calibration_state(conn))


def save_calibration(conn, value: dict, state: str | None = None) -> None:
    """Store ``value`` as the calibration of the current training split (replacing an older one)."""
    stats.put(conn, CALIBRATION_KEY, state or calibration_state(conn), value)
