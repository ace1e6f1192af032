"""Inline SVG plots as plain data for the templates (no user text is ever put in markup here)."""

from __future__ import annotations

import numpy as np


def polyline(t: np.ndarray, v: np.ndarray, *, t0: float, t1: float, lo: float, hi: float,
             width: float, height: float) -> str:
    """SVG ``points`` for a series; gaps (NaN) break nothing, they are skipped."""
    ok = np.isfinite(v)
    if not ok.any():
        return ""
    x = (t[ok] - t0) / max(t1 - t0, 1e-9) * width
    y = height - (v[ok] - lo) / max(hi - lo, 1e-9) * height
    return " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(x, y))


def fap_plot(t_rec, rec, t_syn, syn, *, width: float = 640, height: float = 90) -> dict:
    both = np.concatenate([rec[np.isfinite(rec)], syn[np.isfinite(syn)]])
    if not len(both):
        return {"captured": False}
    lo, hi = float(both.min()), float(both.max())
    pad = 0.05 * (hi - lo or 1.0)
    lo, hi = lo - pad, hi + pad
    t0 = float(min(t_rec.min(), t_syn.min())) if len(t_syn) else float(t_rec.min())
    t1 = float(max(t_rec.max(), t_syn.max())) if len(t_syn) else float(t_rec.max())
    zero = height - (0 - lo) / (hi - lo) * height
    return {"captured": True, "width": width, "height": height, "lo": round(lo, 1), "hi": round(hi, 1),
            "recorded": polyline(t_rec, rec, t0=t0, t1=t1, lo=lo, hi=hi, width=width, height=height),
            "synth": polyline(t_syn, syn, t0=t0, t1=t1, lo=lo, hi=hi, width=width, height=height),
            "zero": round(zero, 1) if lo < 0 < hi else None, "t1": round(t1, 2)}


def sweep_chart(points: list[dict], *, width: float = 360, height: float = 160) -> dict:
    vals = [p[k] for p in points for k in ("validation", "test") if p.get(k) is not None]
    if len(points) < 2 or not vals:
        return {"points": [], "width": width, "height": height}
    lo, hi = min(vals) - 0.02, max(vals) + 0.02
    xs = np.linspace(20, width - 10, len(points))

    def series(key):
        return " ".join(f"{x:.1f},{height - 20 - (p[key] - lo) / (hi - lo) * (height - 30):.1f}"
                        for x, p in zip(xs, points) if p.get(key) is not None)
    return {"width": width, "height": height, "validation": series("validation"), "test": series("test"),
            "ticks": [{"x": round(float(x), 1), "label": p["value"]} for x, p in zip(xs, points)],
            "lo": round(lo, 3), "hi": round(hi, 3), "points": points}
