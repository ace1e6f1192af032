"""Synth runs, their chosen units and frames, evaluations, and the derived-statistics cache."""

from __future__ import annotations

import datetime as _dt
import json

import numpy as np
import sqlalchemy as sa

from avdb.config import FAP_COLUMNS
from avdb.errors import StoreError
from avdb.store import schema as s
from avdb.store.db import fetch_arrays, insert_arrays, next_id

RUN_KINDS = ("user", "sweep", "ablation", "tune")


def create_run(conn, name: str, split: str | None, config_json: str, *, replace: bool = True,
               kind: str = "user", log: dict | None = None) -> int:
    """A new run (replacing one of the same name). ``kind``: only 'user' runs are default runs."""
    if kind not in RUN_KINDS:
        raise StoreError(f"run kind {kind!r} must be one of {', '.join(RUN_KINDS)}")
    old = conn.execute(sa.select(s.synth_runs.c.id).where(s.synth_runs.c.name == name)).first()
    if old:
        if not replace:
            raise StoreError(f"a run named {name!r} exists; choose another --run name")
        delete_run(conn, int(old[0]))
    rid = next_id(conn, s.synth_runs)
    conn.execute(s.synth_runs.insert().values(id=rid, name=name, split=split, config_json=config_json,
                                              log_json=json.dumps(log or {}), kind=kind,
                                              created_at=_dt.datetime.now().replace(microsecond=0)))
    return rid


def reuse_or_create_run(conn, name: str, split: str, config_json: str, *, kind: str = "user",
                        log: dict | None = None) -> int:
    """Run ``name`` for ``split``: the same run when its config and kind are the same (this split's
    takes and every evaluation cleared, other splits kept), else a new run in its place."""
    row = conn.execute(sa.select(s.synth_runs.c.id, s.synth_runs.c.config_json, s.synth_runs.c.kind)
                       .where(s.synth_runs.c.name == name)).first()
    if row is None or row[1] != config_json or (row[2] or "user") != kind:
        return create_run(conn, name, split, config_json, kind=kind, log=log)
    rid = int(row[0])
    for t in (s.synth_units, s.synth_frames):
        conn.execute(sa.text(f"DELETE FROM {t.name} WHERE run_id = :r AND take_id IN "
                             "(SELECT id FROM takes WHERE split = :s)"), {"r": rid, "s": split})
    clear_evaluations(conn, rid)
    return rid


def clear_evaluations(conn, run_id: int) -> None:
    """Every score of run ``run_id`` (CC/RMSE and perceptual measures)."""
    conn.execute(s.evaluations.delete().where(s.evaluations.c.run_id == run_id))
    conn.execute(s.perceptual.delete().where(s.perceptual.c.run_id == run_id))


def delete_run(conn, run_id: int) -> None:
    for t in (s.synth_units, s.synth_frames, s.evaluations, s.perceptual):
        conn.execute(t.delete().where(t.c.run_id == run_id))
    conn.execute(s.synth_runs.delete().where(s.synth_runs.c.id == run_id))


def merge_split_log(conn, run_id: int, split: str, entry: dict) -> dict:
    """Run ``run_id``'s log with ``entry`` as the log of ``split`` (the other splits kept)."""
    row = conn.execute(sa.select(s.synth_runs.c.log_json).where(s.synth_runs.c.id == run_id)).first()
    log = json.loads((row[0] if row else None) or "{}")
    log.setdefault("splits", {})[split] = entry
    return log


def set_run_log(conn, run_id: int, log: dict) -> None:
    conn.execute(s.synth_runs.update().where(s.synth_runs.c.id == run_id).values(log_json=json.dumps(log)))


def save_takes(conn, run_id: int, take_ids: list[int], sels, times: list[np.ndarray], targets) -> None:
    """Chosen units (with their cost breakdown) and frames of many takes, one bulk insert each."""
    if not take_ids:
        return
    n = [len(s.rows) for s in sels]
    insert_arrays(conn, "synth_units", {
        "run_id": np.full(sum(n), run_id, np.int32),
        "take_id": np.repeat(np.array(take_ids, np.int32), n),
        "target_idx": np.concatenate([np.arange(k, dtype=np.int32) for k in n]),
        "unit_id": np.concatenate([s.unit_id for s in sels]).astype(np.int64),
        "target_cost": np.concatenate([s.target_cost for s in sels]).astype(float),
        "join_cost": np.concatenate([s.join_cost for s in sels]).astype(float),
        "backoff": np.concatenate([s.backoff for s in sels]).astype(np.int32),
        "start_s": np.concatenate([t.start_s for t in targets]).astype(float),
        "end_s": np.concatenate([t.end_s for t in targets]).astype(float)})
    f = [len(t) for t in times]
    frames = np.vstack([s.frames for s in sels]).astype(np.float32)
    insert_arrays(conn, "synth_frames", {
        "run_id": np.full(sum(f), run_id, np.int32), "take_id": np.repeat(np.array(take_ids, np.int32), f),
        "frame": np.concatenate([np.arange(k, dtype=np.int32) for k in f]),
        "t_s": np.concatenate(times).astype(float),
        **{c: np.ascontiguousarray(frames[:, j]) for j, c in enumerate(FAP_COLUMNS)}})


def run_row(conn, name: str | None = None):
    """Run ``name``, or by default the newest run of kind 'user' (never a sweep, ablation or tune run)."""
    q = sa.select(s.synth_runs).order_by(s.synth_runs.c.id.desc())
    if name:
        q = q.where(s.synth_runs.c.name == name)
    else:
        q = q.where(sa.func.coalesce(s.synth_runs.c.kind, "user") == "user")
    row = conn.execute(q).mappings().first()
    if row is None:
        names = [r[0] for r in conn.execute(sa.select(s.synth_runs.c.name))]
        if name:
            raise StoreError(f"no run {name!r}; there are: {', '.join(names) or 'none'}")
        if names:
            raise StoreError(f"the store has only sweep/ablation/tune runs ({', '.join(names)}); name one with "
                             "--run, or run `avdb synth --split validation` first")
        raise StoreError("the store has no synth runs yet — run `avdb synth --split validation` first")
    return row


def runs(conn) -> list[dict]:
    return [dict(r) for r in conn.execute(sa.select(s.synth_runs).order_by(s.synth_runs.c.id)).mappings()]


def frames_of(conn, table: str, where: str, params=()) -> dict[str, np.ndarray]:
    """Frames of ``fap_frames`` or ``synth_frames`` as arrays, ordered by take and frame."""
    return fetch_arrays(conn, f"SELECT take_id, frame, t_s, {', '.join(FAP_COLUMNS)} FROM {table} "
                        f"WHERE {where} ORDER BY take_id, frame", params)


def save_perceptual(conn, run_id: int, split: str, method: str, p: dict) -> None:
    conn.execute(s.perceptual.delete().where((s.perceptual.c.run_id == run_id) & (s.perceptual.c.split == split)
                                             & (s.perceptual.c.method == method)))
    conn.execute(s.perceptual.insert().values(run_id=run_id, split=split, method=method,
                                              bilabial_closure=p.get("bilabial_closure"),
                                              bilabial_phones=p.get("bilabial_phones"),
                                              lag_frames=p.get("lag_frames"), cc_at_lag=p.get("cc_at_lag")))


def perceptual_of(conn, run_id: int) -> list[dict]:
    q = sa.select(s.perceptual).where(s.perceptual.c.run_id == run_id)
    return [dict(r) for r in conn.execute(q).mappings()]


def put_tuned(conn, method: str, config_json: str, search: list[dict], state: str) -> None:
    conn.execute(s.tuned_configs.delete().where(s.tuned_configs.c.method == method))
    conn.execute(s.tuned_configs.insert().values(method=method, config_json=config_json,
                                                 search_json=json.dumps(search), state=state,
                                                 tuned_at=_dt.datetime.now().replace(microsecond=0)))


def tuned(conn, method: str) -> dict | None:
    """The stored tuned configuration of ``method``: {config, search, state, tuned_at} or None."""
    row = conn.execute(sa.select(s.tuned_configs).where(s.tuned_configs.c.method == method)).mappings().first()
    if row is None:
        return None
    return {"config": json.loads(row["config_json"]), "search": json.loads(row["search_json"]),
            "state": row["state"], "tuned_at": str(row["tuned_at"])}
