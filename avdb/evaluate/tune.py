"""``avdb tune``: choose the ``avdb`` method's levers on the store's validation split only.

A coordinate search: starting from the built-in ``avdb`` configuration (so a result does not
depend on earlier tunes), each lever in
turn takes every value of its grid (the others held), and keeps the value with the highest
validation CC (Eq. 5, mean over FAPs; ties keep the current value); rounds repeat until nothing
changes or ``rounds`` is reached. The result becomes the store's default ``avdb`` configuration
(``tuned_configs``), which ``avdb synth`` uses. Only validation takes are read (their phones,
MFCCs and recorded FAPs, through :func:`validation_data`); test takes are never read, and
``paper`` is never tuned.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from avdb import levers as _levers
from avdb.config import FAP_COLUMNS, SelectConfig, replace, to_dict, to_json
from avdb.errors import StoreError
from avdb.evaluate.metrics import cc, nanmean
from avdb.evaluate.perceptual import bilabial_closure, lag_frames
from avdb.evaluate.run import evaluate_run
from avdb.store import frames_io, runs_io
from avdb.store.db import Store

SPLIT = "validation"
# The levers and the values tried (0 = off), in the order visited: the ``grid`` of every row of the
# lever table (avdb/levers.py). Order matters little: rounds repeat.
GRID: dict[str, tuple] = dict(_levers.GRID)


@dataclass(frozen=True)
class ValidationData:
    """What tuning reads: the validation takes' targets, frame times, recorded FAPs and phones."""

    take_ids: list[int]
    targets: list
    times: list[np.ndarray]
    take: np.ndarray          # [n] take id per recorded frame
    t_s: np.ndarray
    recorded: np.ndarray      # [n, 15]
    phones: dict


def validation_data(conn) -> ValidationData:
    """Read the validation split (and nothing else held out)."""
    from avdb.evaluate.run import split_phones
    from avdb.synthesis.synthesizer import split_items

    items = split_items(conn, SPLIT)
    rec = frames_io.recorded_frames(conn, split=SPLIT)
    return ValidationData([it.take_id for it in items], [it.targets for it in items], [it.times for it in items],
                          rec["take_id"].astype(np.int64), rec["t_s"],
                          np.column_stack([rec[c] for c in FAP_COLUMNS]), split_phones(conn, SPLIT))


def score_on_validation(store: Store, data: ValidationData, cfg: SelectConfig) -> dict:
    """Synthesize every validation take with ``cfg`` (in memory) and score it."""
    from avdb.synthesis.synthesizer import Synthesizer

    res = Synthesizer(store, cfg, speaker="all", writes=True).select(data.targets, data.times)
    return validation_scores(np.vstack([r.frames for r in res]), data)


def validation_scores(synth: np.ndarray, data: ValidationData) -> dict:
    """What the search table holds per configuration: CC (Eq. 5, mean over FAPs), bilabial closure
    and lag (the perceptual measures of the same names, computed alone: the others are not needed)."""
    ph = (data.phones["take_id"], data.phones["phone"], data.phones["start_s"], data.phones["end_s"])
    closure = bilabial_closure(synth, data.recorded, data.take, data.t_s, *ph)["share"]
    return {"cc": nanmean(cc(synth, data.recorded)),
            "bilabial_closure": None if closure is None or not np.isfinite(closure) else float(closure),
            "lag_frames": lag_frames(synth, data.recorded, data.take)["lag"]}


class ValidationScorer:
    """:func:`score_on_validation` for many configurations of one search, with the same numbers:
    a :class:`avdb.synthesis.search.SplitSearch` loads each selector key's selector once, computes
    each chunk's stacked targets and pre-filter candidates once per selector, and each search once
    per configuration outside :data:`avdb.select.selector.RENDER_ONLY`."""

    def __init__(self, store: Store, data: ValidationData):
        from avdb.synthesis.search import SplitSearch

        self.store, self.data = store, data
        self.search = SplitSearch(store, speaker="all")

    def __call__(self, cfg: SelectConfig) -> dict:
        res = self.search.selections(cfg, SPLIT)
        return validation_scores(np.vstack([r.frames for r in res]), self.data)


def coordinate_search(score: Callable[[SelectConfig], dict], start: SelectConfig, grid: dict[str, tuple], *,
                      rounds: int = 2) -> tuple[SelectConfig, list[dict], dict]:
    """Coordinate ascent of ``score(cfg)['cc']`` over ``grid``; each configuration scored once.

    Returns (best configuration, every point tried: round, lever, value, cc, …, chosen, and the
    best configuration's score)."""
    seen: dict[str, dict] = {}

    def value(cfg):
        key = to_json(cfg)
        if key not in seen:
            seen[key] = score(cfg)
        return seen[key]

    best, table = start, []
    best_cc = value(best)["cc"]
    table.append({"round": 0, "lever": "start", "value": None, **value(best), "chosen": True})
    for r in range(1, rounds + 1):
        changed = False
        for lever, values in grid.items():
            rows = []
            for v in values:
                cfg = replace(best, **{lever: v})
                s = value(cfg)
                rows.append({"round": r, "lever": lever, "value": v, **s, "chosen": False})
            current = getattr(best, lever)
            top = max(rows, key=lambda row: (np.nan_to_num(row["cc"], nan=-1.0), row["value"] == current))
            if top["value"] != current and np.nan_to_num(top["cc"], nan=-1.0) > best_cc:
                best, best_cc, changed = replace(best, **{lever: top["value"]}), top["cc"], True
            for row in rows:
                row["chosen"] = row["value"] == getattr(best, lever)
            table.extend(rows)
        if not changed:
            break
    return best, table, value(best)


def no_validation_message(c: dict[str, int]) -> str:
    """Why there is nothing to tune on, and what would help (a store of one take cannot be split);
    ``c`` is :func:`avdb.store.splits.repetition_counts`."""
    from avdb.wording import plural

    if c["repeated"] == 0:
        held = (f"its {plural(c['sentences'], 'sentence')} {'is' if c['sentences'] == 1 else 'are each'} recorded once"
                if c["sentences"] else "no take records a sentence")
        return (f"no validation takes: tuning scores each setting on a held-out repetition of a sentence whose other "
                f"repetitions train, and the store has {plural(c['takes'], 'take')}: {held} — import at least two "
                "takes of one sentence (more repetitions of more sentences tune better), then `avdb split`")
    return (f"no validation takes although {plural(c['repeated'], 'sentence')} "
            f"{'is' if c['repeated'] == 1 else 'are'} recorded more than once — run `avdb split` "
            "(or `avdb split --set TAKE=validation`)")


def tune(store: Store, *, grid: dict[str, tuple] | None = None, rounds: int = 2, progress=None) -> dict:
    """Tune ``avdb`` on validation; store it as the default ``avdb`` configuration.

    Returns {"config", "start", "search" (the table), "validation" (the best's scores), "seconds"}."""
    from avdb.select.methods import method_config
    from avdb.store.splits import repetition_counts
    from avdb.store.units_io import training_state
    from avdb.synthesis.synthesizer import synth_split

    t0 = time.perf_counter()
    grid = GRID if grid is None else grid
    with store.connect() as conn:
        counts = repetition_counts(conn)
        if not counts["validation"]:           # (before validation_data, whose error only says "split")
            raise StoreError(no_validation_message(counts))
        start = method_config("avdb")
        data = validation_data(conn)
        state = training_state(conn)

    scorer = ValidationScorer(store, data)

    def score(cfg):
        s = scorer(cfg)
        if progress:
            progress(cfg, s)
        return s

    best, table, best_score = coordinate_search(score, replace(start, method="avdb"), grid, rounds=rounds)
    with store.begin() as conn:
        runs_io.put_tuned(conn, "avdb", to_json(best), table, state)
        from avdb.calibration import refresh_calibration

        refresh_calibration(conn)
    synth_split(store, SPLIT, run="tune", cfg=best, kind="tune", log={"tune": {"rounds": rounds}})
    evaluate_run(store, "tune", baselines=False)      # its validation CC, for the report's run list
    return {"config": to_dict(best), "start": to_dict(start), "search": table,
            "validation": best_score,
            "seconds": time.perf_counter() - t0}

