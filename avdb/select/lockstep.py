"""Selection of many utterances at once (DESIGN.md §5): the training units of a store as a
:class:`Selector`, and lock-step batches over utterances: one pre-filter query and one search per
chunk of :data:`CHUNK` utterances, always in input order, so the numbers never depend on who runs
the chunks (one process, workers or Dask)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from avdb.config import SelectConfig
from avdb.errors import StoreError
from avdb.select.scales import cost_scales
from avdb.select.selector import Scales, Selection, Selector, Targets

if TYPE_CHECKING:
    import sqlalchemy as sa

CHUNK = 48        # utterances per lock-step batch (one pre-filter query, one search)
NO_UNITS = ("the store has no training units — import sessions and run `avdb split` "
            "(or mark takes 'train' in takes.tsv) first")


def build_selector(conn: sa.Connection, cfg: SelectConfig, *, speaker: str | None = None,
                   state: str | None = None) -> Selector:
    """Training units (of one speaker, or all) and cost scales, built from the store's tables."""
    from avdb.store.units_io import load_units

    units = load_units(conn, split="train", speaker=speaker, state=state)
    if len(units) == 0:
        who = f" of speaker {speaker!r}" if speaker else ""
        raise StoreError(NO_UNITS.replace("training units", f"training units{who}"))
    sc = cost_scales(units, cfg)
    return Selector(units, Scales(sc["s_a"], sc["s_v"], sc["d_med"]), cfg)


def select_batch(sel: Selector, targets: list[Targets], times: list[np.ndarray], *,
                 exclude_takes: list[int | None] | None = None, chunk: int = CHUNK) -> list[Selection]:
    """Select units for many utterances, ``chunk`` at a time, in order.

    exclude_takes : per utterance, a take whose own units must not be candidates (or None).
    Brute force runs one utterance at a time (its lattices are large)."""
    out: list[Selection] = []
    with one_blas_thread():
        for part, ts, b, c in chunks(sel, targets, times, exclude_takes=exclude_takes, chunk=chunk):
            out.extend(sel.select(part, c, ts, stacked=b))
    return out


def chunks(sel: Selector, targets: list[Targets], times: list[np.ndarray], *,
           exclude_takes: list[int | None] | None = None, chunk: int = CHUNK):
    """The lock-step chunks of :func:`select_batch`, one at a time: (targets, times, stacked batch,
    pre-filter candidates). They depend on the selector's construction-time settings only."""
    size = 1 if sel.cfg.brute_force else chunk
    for a in range(0, len(targets), size):
        part = targets[a:a + size]
        b = sel.stack(part)
        c = sel.candidates(b)
        if exclude_takes is not None:
            own = np.array([-1 if t is None else t for t in exclude_takes[a:a + size]])
            c = c.take(sel.units.take_id[c.row] != own[b.utt[c.q]])
        yield part, times[a:a + size], b, c


def one_blas_thread():
    """BLAS on one thread: selection's matrices are small, and OpenBLAS threads competing with
    DuckDB's (and other processes') cost a 271-frame solve 0.3 s instead of 1 ms (measured)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1, user_api="blas")
