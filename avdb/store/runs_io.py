"""Synth runs, their chosen units and frames, evaluations, and the derived-statistics cache."""

from __future__ import annotations

import datetime as _dt
import json

import numpy as np
import sqlalchemy as sa

from avdb.config import FAP_COLUMNS
from avdb.errors import StoreError
from avdb.store import schema as s
from avdb.store.db import duck, fetch_arrays, insert_arrays, next_id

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
    row = _stored_run(conn, name)
    if row is None or _other_settings(row, config_json, kind):
        return create_run(conn, name, split, config_json, kind=kind, log=log)
    rid = int(row[0])
    for t in (s.synth_units, s.synth_frames):
        conn.execute(sa.text(f"DELETE FROM {t.name} WHERE run_id = :r AND take_id IN "
                             "(SELECT id FROM takes WHERE split = :s)"), {"r": rid, "s": split})
    clear_evaluations(conn, rid)
    return rid


def _stored_run(conn, name: str):
    """(id, config JSON, kind) of the stored run ``name``, or None."""
    return conn.execute(sa.select(s.synth_runs.c.id, s.synth_runs.c.config_json, s.synth_runs.c.kind)
                        .where(s.synth_runs.c.name == name)).first()


def _other_settings(row, config_json: str, kind: str) -> bool:
    """A stored run (id, config JSON, kind) made with other settings than these: reusing its name
    replaces it (:func:`reuse_or_create_run`)."""
    return row[1] != config_json or (row[2] or "user") != kind


def replaces_run(conn, name: str, config_json: str, *, kind: str = "user") -> bool:
    """Whether :func:`reuse_or_create_run` with these settings would replace a stored run ``name``."""
    row = _stored_run(conn, name)
    return row is not None and _other_settings(row, config_json, kind)


def run_kind(conn, name: str) -> str | None:
    """The kind of stored run ``name`` ('user', 'sweep', 'ablation', 'tune'), None if there is none."""
    row = _stored_run(conn, name)
    return None if row is None else (row[2] or "user")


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
    """Chosen units (with their cost breakdown: local target and join cost and the running total
    of the path) and frames of many takes, one bulk insert each."""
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
        "running_cost": np.concatenate([s.running_cost for s in sels]).astype(float),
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
        kind = sa.func.coalesce(s.synth_runs.c.kind, "user")      # the user's own runs first, then the others
        names = [r[0] for r in conn.execute(sa.select(s.synth_runs.c.name).order_by((kind != "user"), s.synth_runs.c.id))]
        # at most 8 names (a demo store holds 37 runs; avdb.wording.listing's form: the store imports no wording)
        listed = ", ".join(names[:8]) + (f", … (+{len(names) - 8} more)" if len(names) > 8 else "")
        if name:
            raise StoreError(f"no run {name!r}; there are: {listed or 'none'}")
        if names:
            raise StoreError(f"the store has only sweep/ablation/tune runs ({listed}); name one with "
                             "--run, or run `avdb synth --split validation` first")
        raise StoreError("the store has no synth runs yet — run `avdb synth --split validation` first")
    return row


def runs(conn) -> list[dict]:
    return [dict(r) for r in conn.execute(sa.select(s.synth_runs).order_by(s.synth_runs.c.id)).mappings()]


def frames_of(conn, table: str, where: str, params=()) -> dict[str, np.ndarray]:
    """Frames of ``fap_frames`` or ``synth_frames`` as arrays, ordered by take and frame."""
    return fetch_arrays(conn, f"SELECT take_id, frame, t_s, {', '.join(FAP_COLUMNS)} FROM {table} "
                        f"WHERE {where} ORDER BY take_id, frame", params)


def synth_take_frames(conn, run_id: int, take_id: int) -> dict[str, np.ndarray]:
    """The frames run ``run_id`` synthesized for take ``take_id`` (columns as :func:`frames_of`)."""
    return frames_of(conn, "synth_frames", "run_id = ? AND take_id = ?", (run_id, take_id))


def paired_frames(conn, run_id: int, split: str) -> dict[str, np.ndarray]:
    """Every recorded frame of the takes of ``split`` beside the frame run ``run_id`` synthesized on
    the same grid: columns ``take_id``, ``t_s``, ``r_fap3`` … (recorded) and ``s_fap3`` …
    (synthesized), ordered by take and frame. Frames the run did not synthesize are left out."""
    cols = ", ".join(f"f.{c} AS r_{c}, s.{c} AS s_{c}" for c in FAP_COLUMNS)
    return fetch_arrays(conn, f"""
        SELECT f.take_id, f.t_s, {cols}
        FROM fap_frames f
        JOIN synth_frames s ON s.take_id = f.take_id AND s.frame = f.frame AND s.run_id = ?
        JOIN takes t ON t.id = f.take_id
        WHERE t.split = ? ORDER BY f.take_id, f.frame""", (run_id, split))


def save_scores(conn, run_id: int, split: str, method: str, s: dict, frames: int) -> None:
    """The scores of one method on one split (``evaluations``): a row per FAP and the mean.
    ``s``: {"cc": {fap: cc}, "cc_mean", "cc_take_mean", "rmse": {fap: rmse}, "rmse_mean"}
    (None where undefined, stored as NULL)."""
    keys = list(s["cc"]) + ["mean"]
    ccs = [s["cc"][k] for k in s["cc"]] + [s["cc_mean"]]
    rm = [s["rmse"][k] for k in s["rmse"]] + [s["rmse_mean"]]
    nanify = lambda v: np.nan if v is None else v  # noqa: E731
    insert_arrays(conn, "evaluations", {
        "run_id": np.full(len(keys), run_id, np.int32), "split": np.array([split] * len(keys), object),
        "method": np.array([method] * len(keys), object), "fap": np.array(keys, object),
        "cc": np.array([nanify(v) for v in ccs], float), "rmse": np.array([nanify(v) for v in rm], float),
        "frames": np.full(len(keys), frames, np.int64),
        "cc_take_mean": np.array([np.nan] * (len(keys) - 1) + [nanify(s["cc_take_mean"])], float)})


def evaluation_ccs(conn, run_id: int) -> list[tuple[str, str, str, float | None]]:
    """Every stored CC of run ``run_id``: (split, method, fap, cc), in a fixed order."""
    return [tuple(r) for r in duck(conn).execute("""
        SELECT split, method, fap, cc FROM evaluations
        WHERE run_id = ? ORDER BY split, method, fap""", [run_id]).fetchall()]


def mean_ccs(conn, run_id: int) -> dict[tuple[str, str], float | None]:
    """(split, method) → the mean CC over FAPs of run ``run_id`` (the ``fap = 'mean'`` rows)."""
    return {(sp, m): c for sp, m, c in duck(conn).execute("""
        SELECT split, method, cc FROM evaluations
        WHERE run_id = ? AND fap = 'mean' ORDER BY split, method""", [run_id]).fetchall()}


def run_units(conn, run_id: int, take_id: int) -> dict[str, np.ndarray]:
    """The units run ``run_id`` chose for take ``take_id``, in target order, with where they came
    from: ``target_idx``, ``start_s``, ``end_s`` (the target), ``target_cost``, ``join_cost``,
    ``running_cost`` (the path's total up to and including the unit), ``backoff``, ``label`` (the
    target phone as in its file), ``unit_phone``, ``src_start``, ``src_end`` and ``source`` (the
    unit's take)."""
    return fetch_arrays(conn, """
        SELECT su.target_idx, su.start_s, su.end_s, su.target_cost, su.join_cost, su.running_cost, su.backoff,
               p.label, u.phone AS unit_phone, u.start_s AS src_start, u.end_s AS src_end, st.name AS source
        FROM synth_units su
        JOIN units u ON u.id = su.unit_id
        JOIN takes st ON st.id = u.take_id
        LEFT JOIN phones p ON p.take_id = su.take_id AND p.idx = su.target_idx
        WHERE su.run_id = ? AND su.take_id = ? ORDER BY su.target_idx""", (run_id, take_id))


def run_takes(conn, run_id: int, split: str) -> dict[str, np.ndarray]:
    """The takes of ``split`` that run ``run_id`` synthesized, by name: ``id``, ``name``,
    ``duration_s`` and ``text`` (the sentence, '' when none)."""
    return fetch_arrays(conn, """
        SELECT t.id, t.name, t.duration_s, coalesce(se.text, '') AS text
        FROM takes t LEFT JOIN sentences se ON se.id = t.sentence_id
        WHERE t.split = ? AND t.id IN (SELECT DISTINCT take_id FROM synth_frames WHERE run_id = ?)
        ORDER BY t.name, t.id""", (split, run_id))


def save_perceptual(conn, run_id: int, split: str, method: str, p: dict) -> None:
    conn.execute(s.perceptual.delete().where((s.perceptual.c.run_id == run_id) & (s.perceptual.c.split == split)
                                             & (s.perceptual.c.method == method)))
    conn.execute(s.perceptual.insert().values(run_id=run_id, split=split, method=method,
                                              bilabial_closure=p.get("bilabial_closure"),
                                              bilabial_phones=p.get("bilabial_phones"),
                                              lag_frames=p.get("lag_frames"), cc_at_lag=p.get("cc_at_lag"),
                                              measures_json=json.dumps(p)))


def perceptual_of(conn, run_id: int) -> list[dict]:
    """The perceptual rows of run ``run_id``: its columns, and every measure of ``measures_json``
    (issue 25; rows stored before it have only the columns)."""
    q = sa.select(s.perceptual).where(s.perceptual.c.run_id == run_id)
    out = []
    for r in conn.execute(q).mappings():
        d = dict(r)
        d.update(json.loads(d.pop("measures_json", None) or "{}"))
        out.append(d)
    return out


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


def run_take_faces(conn, run_id: int) -> dict[str, np.ndarray]:
    """The takes run ``run_id`` synthesized, in name order, with what drawing them needs: columns
    ``id``, ``name``, ``duration_s``, ``audio_path`` and their session's ``fapu_mns``, ``fapu_mw``."""
    return fetch_arrays(conn, """
        SELECT t.id, t.name, t.duration_s, t.audio_path, s.fapu_mns, s.fapu_mw
        FROM takes t JOIN sessions s ON s.id = t.session_id
        WHERE t.id IN (SELECT DISTINCT take_id FROM synth_frames WHERE run_id = ?)
        ORDER BY t.name""", (run_id,))


def run_config(conn, run_id: int) -> dict:
    """The configuration run ``run_id`` was synthesized with (``{}`` if none is stored)."""
    row = conn.execute(sa.select(s.synth_runs.c.config_json).where(s.synth_runs.c.id == run_id)).first()
    return json.loads(row[0]) if row and row[0] else {}
