"""Parameter sweeps and ablations on validation and test: ``avdb evaluate --sweep alpha=0,0.5,1``.

Each point is a stored run (``sweep-<key>=<value>``, ``ablation-<name>``) of kind 'sweep' or
'ablation' (never the default run), scored without baselines, so the report can chart it and
users can choose weights on validation data. The swept key and value, or the ablation's name,
are in the run's log (``sweep`` / ``ablation``), never parsed back from its name.
"""

from __future__ import annotations

from avdb import levers as _levers
from avdb.config import SelectConfig, replace
from avdb.errors import AvdbError, ConfigError
from avdb.evaluate.run import evaluate_run
from avdb.select.methods import ablations, store_config
from avdb.store.db import Store
from avdb.synthesis.search import SplitSearch

# What may be swept, with the type its values are parsed as: every row of the lever table.
SWEEPABLE: dict[str, type] = dict(_levers.SWEEPABLE)


def parse_sweep(text: str) -> tuple[str, list]:
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or key not in SWEEPABLE:
        raise AvdbError(f"--sweep {text!r}: write KEY=V1,V2,… with KEY one of {', '.join(SWEEPABLE)}")
    kind = SWEEPABLE[key]
    parts = [v.strip() for v in values.split(",")]
    if not any(parts):
        raise AvdbError(f"--sweep {text!r}: give at least one value")
    if "" in parts:                                   # (a typo such as 0,,1 was dropped silently)
        raise AvdbError(f"--sweep {text!r}: value {parts.index('') + 1} is empty")
    try:
        vals = [kind(v) for v in parts]
    except ValueError:
        raise AvdbError(f"--sweep {text!r}: values must be {'whole numbers' if kind is int else 'numbers'}") from None
    for v in vals:                                    # each point a configuration that means something
        try:
            replace(SelectConfig(), **{key: v})
        except ConfigError as exc:
            raise AvdbError(f"--sweep {text!r}: {exc}") from None
    return key, vals


def score_config(store: Store, name: str, cfg: SelectConfig, *, kind: str = "user", log: dict | None = None,
                 search: SplitSearch | None = None) -> dict:
    """Synthesize validation and test as run ``name`` and score it: {split: CC mean, perceptual}.
    ``search`` shares selectors, candidates and searches between the configurations of a sweep
    (the same numbers as each alone)."""
    search = search or SplitSearch(store)
    for split in ("validation", "test"):
        search.split(cfg, split, run=name, kind=kind, log=log)
    res = evaluate_run(store, name, baselines=False)
    out = {sp: res["splits"].get(sp, {}).get("cc_mean") for sp in ("validation", "test")}
    out["perceptual"] = {sp: res["splits"][sp].get("perceptual") for sp in res["splits"]}
    return out


def base_config(store: Store, method: str) -> SelectConfig:
    """The store's configuration of ``method`` (the tuned one for ``avdb`` once `avdb tune` ran)."""
    return store_config(store, method)


def run_sweep(store: Store, key: str, values: list, *, method: str = "avdb", search: SplitSearch | None = None) -> dict:
    base = base_config(store, method)
    search = search or SplitSearch(store)
    points = []
    for v in values:
        r = score_config(store, f"sweep-{key}={v:g}", replace(base, **{key: v}), kind="sweep",
                         log={"sweep": {"key": key, "value": v}}, search=search)
        points.append({"value": v, **r})
    return {"key": key, "method": method, "points": points}


def run_ablation(store: Store, *, search: SplitSearch | None = None) -> dict[str, dict]:
    """Each lever of the store's ``avdb`` configuration alone on ``paper`` and removed from it,
    with validation and test CC (stored as ``ablation-<name>`` runs of kind 'ablation')."""
    cfgs = ablations(base_config(store, "avdb"))
    search = search or SplitSearch(store)
    return {name: score_config(store, f"ablation-{name}", cfg, kind="ablation", log={"ablation": name}, search=search)
            for name, cfg in cfgs.items()}
