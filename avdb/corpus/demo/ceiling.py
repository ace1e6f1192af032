"""The headroom of a demo store (issue 25): how well the demo generator's own trajectory, with and
without its per-take drift of the mouth corners and jaw, matches the recorded (marker-derived) FAPs
of the validation and test takes. The drift-free trajectory is the *ceiling*: the most any method
driven by this talker's phones and audio can reach (the drift is in neither); the rest is marker
noise the low-pass leaves. CC as ``avdb evaluate`` computes it (Eq. 5 over a split's frames, mean
over the FAPs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

STAT = "demo_ceiling"      # the statistics-cache key the report reads (state: the corpus folder)


def split_ceiling(recorded: np.ndarray, take: np.ndarray, t_s: np.ndarray, truth: dict[int, tuple]) -> float | None:
    """CC (mean over FAPs) of the generator's trajectories ``truth`` (take id → (t [m], faps [m, 15]))
    read at the recorded frames' times against ``recorded`` [n, 15]; takes without a trajectory are left out."""
    from avdb.evaluate.metrics import cc, nanmean

    keep = np.isin(take, list(truth))
    if not keep.any():
        return None
    gen = np.full(recorded.shape, np.nan)
    for k in np.unique(take[keep]):
        m = take == k
        tt, ff = truth[int(k)]
        gen[m] = np.column_stack([np.interp(t_s[m], tt, ff[:, j]) for j in range(ff.shape[1])])
    v = nanmean(cc(gen[keep], recorded[keep]))
    return float(v) if np.isfinite(v) else None


def demo_ceiling(store, folder: str | Path) -> dict[str, dict[str, float | None]]:
    """split → {"ceiling": CC without the drift, "generator": CC with it} for a demo corpus ``folder``
    imported into ``store``; stored in the statistics cache for the report."""
    from avdb.config import FAP_COLUMNS
    from avdb.corpus.demo.generate import NODRIFT, read_truth
    from avdb.store import frames_io, stats

    folder = Path(folder)
    out: dict[str, dict[str, float | None]] = {}
    with store.begin() as conn:
        for split in ("validation", "test"):
            rec = frames_io.recorded_frames(conn, split=split)
            if not len(rec["t_s"]):
                continue
            names = frames_io.split_takes(conn, split)
            R = np.column_stack([rec[c] for c in FAP_COLUMNS])
            take = rec["take_id"].astype(np.int64)
            row = {}
            for key, suffix in (("ceiling", NODRIFT), ("generator", "faps.csv")):
                truth = {int(i): read_truth(folder / f"{n}.{suffix}") for i, n in zip(names["id"], names["name"])
                         if (folder / f"{n}.{suffix}").exists()}
                row[key] = split_ceiling(R, take, rec["t_s"], truth)
            out[split] = row
        stats.put(conn, STAT, "demo", out)
    return out


def stored_ceiling(conn) -> dict | None:
    """The headroom :func:`demo_ceiling` stored (None: not a demo store)."""
    from avdb.store import stats

    return stats.get(conn, STAT, "demo")


def describe(ceiling: dict) -> str:
    """One line: the ceiling and the generator's own CC per split."""
    f = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
    parts = [f"{sp} {f(v.get('ceiling'))} (with drift {f(v.get('generator'))})" for sp, v in ceiling.items()]
    return "ceiling, the generator's trajectory without its drift, CC: " + ", ".join(parts)
