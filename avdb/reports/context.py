"""The documented context of every report page, built from the store (reports only read it).

One dataclass per page: :class:`IndexPage`, :class:`SplitPage`, :class:`TakePage`. Templates use
only these fields; tests check them.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field

import numpy as np

from avdb.mpeg4 import FAP_COLUMNS, FAP_IDS, FAP_NAMES, FAP_TABLE
from avdb.store import corpus_io, frames_io, runs_io
from avdb.store.corpus_ops import corpus_info


def slug(name: str) -> str:
    """A file-name-safe slug of any stored name (never a path): [A-Za-z0-9_-] plus a short hash."""
    base = re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-")[:60] or "take"
    return f"{base}-{hashlib.sha1(name.encode('utf-8', 'surrogatepass')).hexdigest()[:8]}"


@dataclass
class ScoreRow:
    fap: str
    name: str
    values: dict[str, float | None]     # column key ("run:validation", …) → CC
    captured: bool = True               # False when the corpus has no FDP for this FAP


@dataclass
class IndexPage:
    title: str
    corpus: dict
    run: dict
    config: dict
    runs: list[dict]
    columns: list[tuple[str, str]]      # (key, label)
    table: list[ScoreRow]
    means: dict[str, float | None]
    splits: list[dict]                  # name, takes, page
    sweeps: dict[str, dict]             # parameter → its chart (reports/svg.py sweep_chart: series, ticks, points)
    not_captured: list[str]
    ablation: list[dict]                # name, validation, test (ablation runs, then the baselines)
    perceptual: list[dict] = field(default_factory=list)   # method, <split>_closure, <split>_lag
    tuned: dict | None = None           # the store's tuned avdb default: levers, tuned_at, stale, search
    perceptual_defs: dict = field(default_factory=lambda: perceptual_definitions())   # measure → one line
    ceiling: dict | None = None         # a demo store's headroom: split → CC of the drift-free generator
    live: dict | None = None            # the stored look-ahead sweep of avdb stream (live_sweep)


@dataclass
class SplitPage:
    title: str
    split: str
    run: str
    takes: list[dict]                   # name, page, cc_mean, frames
    table: list[ScoreRow]
    columns: list[tuple[str, str]]


@dataclass
class TakePage:
    title: str
    take: str
    split: str
    run: str
    text: str | None
    audio: str | None
    plots: list[dict]                   # fap, name, svg fields
    units: list[dict]
    timeline: list[dict]
    player: dict = field(default_factory=dict)


def eval_table(conn, run_id: int, run_name: str = "run") -> tuple[list[tuple[str, str]], list[ScoreRow], dict]:
    """Per-FAP CC columns (``method:split`` keys; the run's own column labelled with its name)."""
    d = runs_io.evaluation_ccs(conn, run_id)
    # train_mean has no variance, so no CC: it is in the store for RMSE only
    methods = ["run"] + sorted({m for _, m, _, _ in d if m not in ("run", "train_mean")})
    splits = [s for s in ("validation", "test") if any(r[0] == s for r in d)]
    columns = [(f"{m}:{s}", f"{run_name if m == 'run' else m} {s}") for m in methods for s in splits]
    val = {(s, m, f): c for s, m, f, c in d}
    table = []
    for f in FAP_IDS:
        values = {k: val.get((k.split(":")[1], k.split(":")[0], str(f))) for k, _ in columns}
        captured = any(v is not None for v in values.values()) or not columns   # not evaluated yet ≠ not captured
        table.append(ScoreRow(str(f), FAP_NAMES[f], values, captured))
    means = {k: val.get((k.split(":")[1], k.split(":")[0], "mean")) for k, _ in columns}
    return columns, table, means


def run_summaries(conn) -> list[dict]:
    out = []
    for r in runs_io.runs(conn):
        ev = runs_io.mean_ccs(conn, r["id"])
        cfg = json.loads(r["config_json"])
        out.append({"name": r["name"], "method": cfg.get("method"), "created_at": str(r["created_at"]),
                    "validation": ev.get(("validation", "run")), "test": ev.get(("test", "run")),
                    "config": cfg, "kind": r.get("kind") or "user", "log": json.loads(r.get("log_json") or "{}")})
    return out


def sweeps(summaries: list[dict]) -> dict[str, list[dict]]:
    """Sweep runs (kind 'sweep') grouped by swept parameter, from the key and value in their log."""
    out: dict[str, list[dict]] = {}
    for r in summaries:
        point = r.get("log", {}).get("sweep")
        if r.get("kind") == "sweep" and point:
            out.setdefault(point["key"], []).append({"value": f"{point['value']:g}", "validation": r["validation"],
                                                     "test": r["test"]})
    for v in out.values():
        v.sort(key=lambda p: float(p["value"]))
    return out


def ablation_rows(summaries: list[dict], means: dict) -> list[dict]:
    rows = [{"name": r["log"].get("ablation", r["name"]), "validation": r["validation"], "test": r["test"],
             "kind": "run"} for r in summaries if r.get("kind") == "ablation"]
    if rows:
        for m in sorted({k.split(":")[0] for k in means} - {"run", "train_mean"}):
            rows.append({"name": m, "validation": means.get(f"{m}:validation"), "test": means.get(f"{m}:test"),
                         "kind": "baseline"})
    return rows


def take_frames(conn, run_id: int, take_id: int):
    rec = frames_io.recorded_frames(conn, take_id=take_id)
    syn = runs_io.synth_take_frames(conn, run_id, take_id)
    return rec, syn


def session_player(conn, take_id: int) -> dict:
    row = corpus_io.take_session_face(conn, take_id)
    neutral = json.loads(row[0])["fdp"] if row else {}
    return {"neutral": neutral, "fapu": {"MNS": row[1] if row else None, "MW": row[2] if row else None},
            "table": {str(k): [v[0], v[1], v[2], v[3]] for k, v in FAP_TABLE.items()},
            "fap_ids": list(FAP_IDS)}


def stream_json(frames: dict) -> dict:
    if not len(frames["t_s"]):
        return {"t": [], "faps": []}
    mat = np.column_stack([frames[c] for c in FAP_COLUMNS])
    return {"t": [round(float(x), 4) for x in frames["t_s"]],
            "faps": [[None if not np.isfinite(v) else round(float(v), 1) for v in row] for row in mat]}


def corpus_summary(conn) -> dict:
    info = corpus_info(conn)
    info["phone_inventory"] = list(info["phone_inventory"].items())
    return info


def take_list(conn, run_id: int, split: str) -> list[dict]:
    d = runs_io.run_takes(conn, run_id, split)
    return [{"id": int(i), "name": str(n), "duration_s": float(du), "text": t if isinstance(t, str) and t else None,
             "page": f"take-{slug(str(n))}.html"} for i, n, du, t in zip(d["id"], d["name"], d["duration_s"], d["text"])]


# The measures shown beside closure and lag (avdb.evaluate.perceptual.DEFINITIONS); shares in %.
PERCEPTUAL_EXTRA: tuple[str, ...] = ("labiodental_contact", "rounding", "interpenetration", "silence_stillness",
                                     "jitter")
PERCEPTUAL_SHARES = frozenset({"labiodental_contact", "rounding", "interpenetration"})


def perceptual_definitions() -> dict[str, str]:
    """One line per measure shown (the report's legend)."""
    from avdb.evaluate.perceptual import DEFINITIONS

    return {k: DEFINITIONS[k] for k in ("bilabial_closure", *PERCEPTUAL_EXTRA, "lag_frames")}


def perceptual_rows(conn, run_id: int) -> list[dict]:
    """Bilabial closure (share), lag (frames) and the issue-25 measures of the run and each baseline,
    per split (keys ``<split>_<measure>``)."""
    rows: dict[str, dict] = {}
    for r in runs_io.perceptual_of(conn, run_id):
        d = rows.setdefault(r["method"], {"method": r["method"]})
        d[f"{r['split']}_closure"] = r["bilabial_closure"]
        d[f"{r['split']}_lag"] = r["lag_frames"]
        for k in PERCEPTUAL_EXTRA:            # issue 25 (rows stored before it: absent, shown as –)
            d[f"{r['split']}_{k}"] = r.get(k)
    order = ["run"] + sorted(m for m in rows if m != "run")
    return [rows[m] for m in order if m in rows]


def tuned_summary(conn) -> dict | None:
    """The store's tuned avdb configuration (``avdb tune``): its levers (with what each does, from
    the lever table), when, whether the training split changed since, and the search table."""
    from avdb.levers import BY_NAME, LEVER_NAMES
    from avdb.store.units_io import training_state

    t = runs_io.tuned(conn, "avdb")
    if t is None:
        return None
    cfg = t["config"]
    shown = {k: cfg[k] for k in ("alpha", "candidates")}
    shown.update({k: cfg.get(k) for k in LEVER_NAMES if cfg.get(k)})
    return {"levers": shown, "docs": {k: BY_NAME[k].doc for k in shown}, "tuned_at": t["tuned_at"],
            "stale": t["state"] != training_state(conn), "search": t["search"]}


def live_sweep(conn) -> dict | None:
    """The look-ahead sweep of ``avdb stream`` kept in the store (``python -m avdb.live.measure
    sweep``), as rows for the report: look-ahead, streamed CC and closure, latency, dropped frames,
    beside offline synthesis of the same audio. None when none was measured on this training split."""
    from avdb.store.live_io import stored_sweep

    s = stored_sweep(conn)
    if not s or not s.get("streamed"):
        return None
    rows = []
    for r in s["streamed"]:
        lat = r.get("latency_ms") or {}
        rows.append({"lookahead_ms": r["lookahead_ms"], "cc": r.get("cc"), "closure": r.get("bilabial_closure"),
                     "p50": lat.get("p50"), "p95": lat.get("p95"), "dropped": r.get("dropped"),
                     "frames": r.get("frames"), "load": r.get("load")})
    paced = next((r.get("paced_take") for r in s["streamed"] if r.get("paced_take")), None)
    return {"split": s.get("split"), "takes": s.get("takes"), "front_end": s.get("front_end"), "fps": s.get("fps"),
            "measured_at": s.get("measured_at"), "levers": s.get("levers") or {}, "offline": s.get("offline") or {},
            "rows": rows, "paced_take": paced}
