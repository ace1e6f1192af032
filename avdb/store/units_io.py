"""Loading the training units and their recorded FAP frames as numpy arrays (one bulk scan each).

:class:`UnitTable` is what unit selection runs on: one row per training unit, its acoustic
vector, edge FAPs, neighbours in its own take (for Eq. 3 context), and a FAP bank holding every
training take's recorded frames on one global time axis (for concatenation).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from avdb.config import FAP_COLUMNS, MFCC_COLUMNS
from avdb.store.db import fetch_arrays, raw
from avdb.store.frames_io import split_by_take

if TYPE_CHECKING:
    import sqlalchemy as sa

TAKE_SPACING_S = 10_000.0   # takes sit this far apart on the FAP bank's global time axis


@dataclass(frozen=True)
class UnitTable:
    """Training units, row-aligned arrays. Row order is ``id`` order (take, then position)."""

    id: np.ndarray            # [N] int
    take_id: np.ndarray       # [N] int
    idx: np.ndarray           # [N] position in the take
    phone: np.ndarray         # [N] object (str)
    phone_class: np.ndarray   # [N] object (str)
    is_vowel: np.ndarray      # [N] bool
    start_s: np.ndarray       # [N] s
    end_s: np.ndarray         # [N] s
    acoustic: np.ndarray      # [N, 48] float32 (CMS MFCC thirds, not std-normalised)
    fap_first: np.ndarray     # [N, 15] float32 FAPU (NaN = not captured)
    fap_last: np.ndarray      # [N, 15] float32 FAPU
    prev_row: np.ndarray      # [N] row of the previous unit in the same take, −1 if none
    next_row: np.ndarray      # [N] row of the next unit in the same take, −1 if none
    mfcc_std: np.ndarray      # [16] corpus-wide std of training MFCCs
    bank_t: np.ndarray        # [F] global time (take offset + t_s) of every training FAP frame
    bank: np.ndarray          # [F, 15] float32 recorded FAPs
    take_offset: dict[int, float]
    take_span: dict[int, tuple[float, float]]   # take → (first, last) frame time, s
    state: str                # fingerprint of the training split this table was built from

    def __len__(self) -> int:
        return len(self.id)

    @property
    def row_of_id(self) -> dict[int, int]:
        return {int(u): i for i, u in enumerate(self.id)}


def training_state(conn, split: str = "train") -> str:
    """A fingerprint of the split's takes and units: changes when splits or features change.
    Either connection kind (:func:`avdb.store.db.duck`)."""
    from avdb.store.db import duck

    row = duck(conn).execute(
        "SELECT count(*), coalesce(sum(u.id * 7 + u.take_id), 0), coalesce(max(u.id), 0) "
        "FROM units u JOIN takes t ON t.id = u.take_id WHERE t.split = ?", [split]).fetchone()
    return hashlib.sha1(repr(tuple(row)).encode()).hexdigest()[:16]


def _scope(split: str, speaker: str | None) -> tuple[str, tuple]:
    """SQL condition on takes ``t`` for a split, optionally one speaker's takes only."""
    if speaker is None:
        return "t.split = ?", (split,)
    return ("t.split = ? AND t.session_id IN (SELECT s.id FROM sessions s JOIN speakers sp "
            "ON sp.id = s.speaker_id WHERE sp.name = ?)", (split, speaker))


def content_fingerprint(duck, *, split: str = "train", speaker: str | None = None) -> str:
    """A fingerprint of the *contents* of a split's training data — every unit (phones, times,
    acoustic vectors, edge FAPs) and every FAP frame of its takes — by DuckDB ``hash`` aggregates
    (≈ 40 ms at 1 h). MFCC frames need no hash of their own: the units' acoustic vectors are their
    means over each third of every phone, and the phones tile each take. Equal data give equal
    fingerprints; a changed value, split or take changes it. ``duck``: a DuckDB connection
    (:meth:`Store.read`, or ``raw(conn)``)."""
    cond, params = _scope(split, speaker)
    faps = ", ".join(f"f.{c}" for c in FAP_COLUMNS)
    row = duck.execute(
        "SELECT (SELECT count(*) || ':' || coalesce(bit_xor(hash(u.id, u.take_id, u.idx, u.phone, u.phone_class, "
        "u.is_vowel, u.start_s, u.end_s, u.acoustic, u.fap_first, u.fap_last)), 0) "
        f"FROM units u JOIN takes t ON t.id = u.take_id WHERE {cond}), "
        f"(SELECT count(*) || ':' || coalesce(bit_xor(hash(f.take_id, f.frame, f.t_s, {faps})), 0) "
        f"FROM fap_frames f JOIN takes t ON t.id = f.take_id WHERE {cond})", list(params * 2)).fetchone()
    return hashlib.sha1(repr((split, speaker, tuple(row))).encode()).hexdigest()[:20]


def unit_speakers(duck, *, split: str = "train") -> dict[str, int]:
    """Speaker name → number of ``split`` units (``duck``: a DuckDB connection)."""
    return {str(n): int(k) for n, k in duck.execute(
        "SELECT sp.name, count(*) FROM units u JOIN takes t ON t.id = u.take_id JOIN sessions s "
        "ON s.id = t.session_id JOIN speakers sp ON sp.id = s.speaker_id WHERE t.split = ? "
        "GROUP BY sp.name ORDER BY sp.name", [split]).fetchall()}


def train_takes(duck, *, split: str = "train") -> dict[int, tuple[str, str]]:
    """Take id → (take name, speaker name) of the ``split`` takes (``duck``: a DuckDB connection)."""
    return {int(i): (str(n), str(sp)) for i, n, sp in duck.execute(
        "SELECT t.id, t.name, sp.name FROM takes t JOIN sessions s ON s.id = t.session_id "
        "JOIN speakers sp ON sp.id = s.speaker_id WHERE t.split = ?", [split]).fetchall()}


def take_sentences(duck, *, split: str = "train") -> dict[int, int | None]:
    """Take id → sentence id (None: no sentence) of the ``split`` takes (``duck``: a DuckDB connection)."""
    return {int(i): (None if se is None else int(se)) for i, se in duck.execute(
        "SELECT id, sentence_id FROM takes WHERE split = ? ORDER BY id", [split]).fetchall()}


def load_units(conn: sa.Connection, *, split: str = "train", speaker: str | None = None,
               state: str | None = None) -> UnitTable:
    """All units of ``split`` takes (of one ``speaker``, or all) with their FAP frames (bulk numpy scans)."""
    cond, params = _scope(split, speaker)
    where = f"FROM units u JOIN takes t ON t.id = u.take_id WHERE {cond}"
    u = fetch_arrays(conn, "SELECT u.id, u.take_id, u.idx, u.phone, u.phone_class, u.is_vowel, "
                     f"u.start_s, u.end_s {where} ORDER BY u.id", params)
    n = len(u["id"])

    def matrix(col: str, width: int) -> np.ndarray:
        flat = fetch_arrays(conn, f"SELECT unnest(u.{col}) AS v {where} ORDER BY u.id", params)["v"]
        return np.asarray(flat, dtype=np.float32).reshape(n, width)

    acoustic, first, last = matrix("acoustic", 48), matrix("fap_first", 15), matrix("fap_last", 15)
    take, idx = u["take_id"].astype(np.int64), u["idx"].astype(np.int64)
    same_prev = np.r_[False, (take[1:] == take[:-1]) & (idx[1:] == idx[:-1] + 1)]
    same_next = np.r_[same_prev[1:], False]
    rows = np.arange(n)
    prev_row = np.where(same_prev, rows - 1, -1)
    next_row = np.where(same_next, rows + 1, -1)
    std = fetch_arrays(conn, "SELECT " + ", ".join(f"stddev_pop(m.{c}) AS {c}" for c in MFCC_COLUMNS)
                       + f" FROM mfcc_frames m JOIN takes t ON t.id = m.take_id WHERE {cond}", params)
    mfcc_std = np.array([float(np.nan_to_num(std[c][0], nan=1.0)) if len(std[c]) else 1.0
                         for c in MFCC_COLUMNS], dtype=np.float32)
    mfcc_std[~(mfcc_std > 1e-6)] = 1.0
    f = fetch_arrays(conn, "SELECT f.take_id, f.t_s, " + ", ".join(f"f.{c}" for c in FAP_COLUMNS)
                     + f" FROM fap_frames f JOIN takes t ON t.id = f.take_id WHERE {cond} "
                     "ORDER BY f.take_id, f.frame", params)
    takes = np.unique(f["take_id"])
    offset = {int(k): float(i * TAKE_SPACING_S) for i, k in enumerate(takes)}
    ft = f["take_id"].astype(np.int64)
    off = np.zeros(len(ft))
    span = {}
    for k, sl in split_by_take(ft):
        off[sl] = offset[k]
        span[k] = (float(f["t_s"][sl.start]), float(f["t_s"][sl.stop - 1]))
    bank = np.empty((len(ft), len(FAP_COLUMNS)), dtype=np.float32)
    for j, c in enumerate(FAP_COLUMNS):         # column by column, freeing each as it is copied
        bank[:, j] = f.pop(c)
    return UnitTable(
        id=u["id"].astype(np.int64), take_id=take, idx=idx, phone=u["phone"].astype(object),
        phone_class=u["phone_class"].astype(object), is_vowel=u["is_vowel"].astype(bool),
        start_s=u["start_s"].astype(float), end_s=u["end_s"].astype(float), acoustic=acoustic,
        fap_first=first, fap_last=last, prev_row=prev_row, next_row=next_row, mfcc_std=mfcc_std,
        bank_t=f["t_s"].astype(np.float64) + off, bank=bank, take_offset=offset, take_span=span,
        state=state or content_fingerprint(raw(conn), split=split, speaker=speaker))
