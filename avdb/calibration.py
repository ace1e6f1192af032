"""A store's ARKit calibration (:mod:`avdb.retarget.calibration`): computed and stored by the
writing commands, read by the rest.

- :func:`refresh_calibration` (``conn`` of a write transaction): the writing commands (import,
  split, featurize, tune) call it once their changes are in, so the calibration in
  ``stats_cache`` belongs to the current training split.
- :func:`calibration_of` (a store): what every export uses. The stored calibration when it is
  current; otherwise computed in memory from the training frames, **without writing the store**
  (a read-only command leaves the file byte-identical).

Like :mod:`avdb.importer`, this module joins layers: the queries are in
:mod:`avdb.store.calibration_io`, the maths in :mod:`avdb.retarget.calibration`.
"""

from __future__ import annotations

from avdb.store import calibration_io


def compute_calibration(conn) -> dict:
    """The calibration of the store's current training frames (raises ``StoreError`` when it has
    none)."""
    from avdb.retarget.calibration import calibration_from_frames, store_fapu_mm

    F, mns, mw = calibration_io.training_faps(conn)
    return calibration_from_frames(F, fapu_mm=store_fapu_mm(mns, mw), releases=calibration_io.release_faps(conn))


def refresh_calibration(conn) -> dict | None:
    """Compute and store the calibration inside the caller's write transaction (unless the one
    stored already belongs to this training split: it would be computed again the same); None (and
    nothing stored) while the store has no training frames (before ``avdb split``)."""
    from avdb.errors import StoreError

    state = calibration_io.calibration_state(conn)
    stored = calibration_io.stored_calibration(conn, state)
    if stored is not None:
        return stored
    try:
        cal = compute_calibration(conn)
    except StoreError:
        return None
    calibration_io.save_calibration(conn, cal, state)
    return cal


def calibration_of(store) -> dict:
    """The store's calibration: the stored one if it is current, else computed in memory (kept
    for this process, never written)."""
    with store.connect() as conn:
        state = calibration_io.calibration_state(conn)
        stored = calibration_io.stored_calibration(conn, state)
    if stored is not None:
        return stored

    def compute():
        with store.connect() as conn:
            return compute_calibration(conn)

    return store.memoised(calibration_io.CALIBRATION_KEY, state, compute)
