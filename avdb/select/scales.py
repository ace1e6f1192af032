"""Cost normalisers (DESIGN.md §5 step 4): the median target and join costs of the training
corpus, so that α balances comparable magnitudes. Computed from a fixed-seed sample of units."""

from __future__ import annotations

import numpy as np

from avdb.config import SelectConfig
from avdb.select.costs import neighbour_table, target_costs
from avdb.store.units_io import UnitTable


def cost_scales(units: UnitTable, cfg: SelectConfig = SelectConfig(), *, n_pairs: int = 4000,
                seed: int = 0) -> dict[str, float]:
    """s_a: median Eq. 3 cost between random same-phone training units (each as the other's
    target, in context); s_v: median Eq. 4 distance between random training units;
    d_med: median one-phone acoustic distance (the unit of the edge and back-off penalties)."""
    rng = np.random.default_rng(seed)
    n = len(units)
    if n < 2:
        return {"s_a": 1.0, "s_v": 1.0, "d_med": 1.0}
    norm = units.acoustic / np.tile(units.mfcc_std, 3)
    a = rng.integers(0, n, n_pairs)
    order = np.argsort(units.phone.astype(str), kind="stable")
    phones_sorted = units.phone.astype(str)[order]
    lo = np.searchsorted(phones_sorted, phones_sorted, side="left")
    hi = np.searchsorted(phones_sorted, phones_sorted, side="right")
    pos = np.empty(n, dtype=np.int64)
    pos[order] = np.arange(n)
    pa = pos[a]
    b = order[lo[pa] + (rng.random(n_pairs) * (hi[pa] - lo[pa])).astype(np.int64)]
    ok = a != b
    a, b = a[ok], b[ok]
    d_med = float(np.median(np.linalg.norm(norm[a] - norm[b], axis=1))) if len(a) else 1.0
    d_med = d_med if d_med > 0 else 1.0
    nb = neighbour_table(units.prev_row, units.next_row)
    # Pseudo-targets: unit a in its own context plays the target; b is the candidate.
    ctx = np.stack([np.where(nb[m + 2][a] >= 0, nb[m + 2][a], a) if m else a for m in (-2, -1, 0, 1, 2)], 1)
    t_ac = norm[ctx.reshape(-1)]
    cand_t = np.arange(len(a)) * 5 + 2
    tc = target_costs(t_ac, np.repeat(units.is_vowel[a], 5), cand_t, b, norm, nb,
                      weights=cfg.context_weights, edge_penalty=cfg.edge_penalty * d_med)
    s_a = float(np.median(tc)) if len(tc) else 1.0
    c, d = rng.integers(0, n, n_pairs), rng.integers(0, n, n_pairs)
    jv = np.linalg.norm(np.nan_to_num(units.fap_last[c] - units.fap_first[d]), axis=1)
    s_v = float(np.median(jv))
    return {"s_a": s_a if s_a > 0 else 1.0, "s_v": s_v if s_v > 0 else 1.0, "d_med": d_med}
