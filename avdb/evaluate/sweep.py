"""Parameter sweeps and ablations on validation and test: ``avdb evaluate --sweep alpha=0,0.5,1``.

Each point is a stored run (``sweep-<key>=<value>``, ``ablation-<name>``) scored without
baselines, so the report can chart it and users can choose weights on validation data.
"""

from __future__ import annotations

from avdb.config import SelectConfig, replace
from avdb.errors import AvdbError
from avdb.evaluate.run import evaluate_run
from avdb.select.methods import ablations, method_config
from avdb.select.synth import synth_split
from avdb.store.db import Store

SWEEPABLE = {"alpha": float, "candidates": int, "prefilter": int, "trajectory_smooth": float,
             "class_weight": float, "guide_weight": float, "guide_blend": float, "duration_weight": float}


def parse_sweep(text: str) -> tuple[str, list]:
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or key not in SWEEPABLE:
        raise AvdbError(f"--sweep {text!r}: write KEY=V1,V2,… with KEY one of {', '.join(SWEEPABLE)}")
    try:
        vals = [SWEEPABLE[key](v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise AvdbError(f"--sweep {text!r}: values must be numbers") from None
    if not vals:
        raise AvdbError(f"--sweep {text!r}: give at least one value")
    return key, vals


def score_config(store: Store, name: str, cfg: SelectConfig) -> dict:
    for split in ("validation", "test"):
        synth_split(store, split, run=name, cfg=cfg)
    res = evaluate_run(store, name, baselines=False)
    return {sp: res["splits"].get(sp, {}).get("cc_mean") for sp in ("validation", "test")}


def run_sweep(store: Store, key: str, values: list, *, method: str = "avdb") -> dict:
    base = method_config(method)
    points = []
    for v in values:
        r = score_config(store, f"sweep-{key}={v:g}", replace(base, **{key: v}))
        points.append({"value": v, **r})
    return {"key": key, "method": method, "points": points}


def run_ablation(store: Store) -> dict[str, dict]:
    """Each lever's validation and test CC beside ``paper`` (stored as ``ablation-<name>`` runs)."""
    return {name: score_config(store, f"ablation-{name}", cfg) for name, cfg in ablations().items()}
