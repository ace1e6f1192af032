"""Plain-text tables of evaluation results (what ``avdb evaluate`` and ``avdb demo`` print)."""

from __future__ import annotations

from avdb.config import FAP_IDS


def _f(v) -> str:
    return "   -  " if v is None else f"{v:6.3f}"


def cc_table(res: dict) -> str:
    """Table 2 style: per-FAP CC for validation and test, the run beside the baselines."""
    splits = [s for s in ("validation", "test") if s in res["splits"]]
    methods: list[str] = ["run"] + [m for m in res["baselines"] if m != "train_mean"]
    names: dict[str, str] = {"run": res["run"]}
    head = "FAP   " + "  ".join(f"{(names.get(m, m))[:13]:>13} {s[:4]:>4}" for m in methods for s in splits)
    lines = [f"correlation coefficient (Eq. 5) per FAP, run {res['run']!r}", head]

    def get(m, s):
        return res["splits"][s] if m == "run" else res["baselines"][m].get(s, {"cc": {}, "cc_mean": None})

    for f in FAP_IDS:
        k = str(f)
        lines.append(f"#{k:<4} " + "  ".join(f"{'':>10}{_f(get(m, s)['cc'].get(k))}" for m in methods for s in splits))
    lines.append("mean  " + "  ".join(f"{'':>10}{_f(get(m, s)['cc_mean'])}" for m in methods for s in splits))
    for s in splits:
        d = res["splits"][s]
        lines.append(f"{s}: {d['takes']} takes, {d['frames']} frames; mean of per-take CC "
                     f"{_f(d['cc_take_mean']).strip()}; RMSE {_f(d['rmse_mean']).strip()} FAPU")
    lines.append(perceptual_table(res))
    return "\n".join(lines)


def perceptual_table(res: dict) -> str:
    """Bilabial closure (share of /p b m/ closed to ≥ 80 % of the recorded closure) and lag (frames)."""
    splits = [s for s in ("validation", "test") if s in res["splits"]]
    rows = [(res["run"], {s: res["splits"][s].get("perceptual") for s in splits})]
    rows += [(m, {s: d.get(s, {}).get("perceptual") for s in splits}) for m, d in res["baselines"].items()
             if m != "train_mean"]
    head = f"{'perceptual':<16}" + "".join(f"  closure {s[:4]:<4}  lag {s[:4]:<4}" for s in splits)
    lines = [head]
    for name, per in rows:
        cells = []
        for s in splits:
            p = per.get(s) or {}
            c = p.get("bilabial_closure")
            cells.append(f"  {'   -   ' if c is None else f'{100 * c:6.1f}%':>12}  {p.get('lag_frames', '-'):>8}")
        lines.append(f"{name[:16]:<16}" + "".join(cells))
    return "\n".join(lines)
