"""``avdb evaluate``: score a synth run and the baselines per FAP on validation and test.

Stages: load the run's synthesized frames and the recorded frames of the same takes (same grid)
→ fit the baselines on the training split → predict the same frames → CC (Eq. 5), per-take CC
mean, RMSE → store in ``evaluations`` → the JSON object of DESIGN.md §7.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from avdb.config import EVAL_SPLITS, FAP_COLUMNS, FAP_IDS, EvalConfig
from avdb.errors import StoreError
from avdb.evaluate import baselines as bl
from avdb.evaluate.metrics import cc, nanmean, rmse, take_mean_cc
from avdb.evaluate.perceptual import closed_levels, perceptual
from avdb.store import frames_io, runs_io, stats
from avdb.store.db import Store
from avdb.store.frames_io import mfcc_by_take
from avdb.store.runs_io import save_scores
from avdb.store.units_io import UnitTable, load_units


@dataclass(frozen=True)
class SplitFrames:
    take: np.ndarray        # [n] take id per frame
    t_s: np.ndarray         # [n]
    recorded: np.ndarray    # [n, 15]
    synth: np.ndarray       # [n, 15]


def split_frames(conn, run_id: int, split: str) -> SplitFrames | None:
    """The recorded and synthesized frames of run ``run_id`` on ``split`` (None: it has none)."""
    d = runs_io.paired_frames(conn, run_id, split)
    if not len(d["take_id"]):
        return None
    return SplitFrames(d["take_id"].astype(np.int64), d["t_s"],
                       np.column_stack([d[f"r_{c}"] for c in FAP_COLUMNS]),
                       np.column_stack([d[f"s_{c}"] for c in FAP_COLUMNS]))


def frame_features(mfcc: dict, take: np.ndarray, t_s: np.ndarray, context: int) -> np.ndarray:
    parts = []
    for k in np.unique(take):
        m = take == k
        mt, mc = mfcc[int(k)]
        parts.append((m, bl.context_features(mt, mc, t_s[m], context=context)))
    out = np.zeros((len(take), parts[0][1].shape[1]))
    for m, f in parts:
        out[m] = f
    return out


def bank_frames(units: UnitTable) -> tuple[np.ndarray, np.ndarray]:
    """(take id, t_s) of every training FAP frame in the units' bank."""
    offsets = np.array(sorted(units.take_offset.items(), key=lambda kv: kv[1]))
    i = np.searchsorted(offsets[:, 1], units.bank_t, side="right") - 1
    return offsets[i, 0].astype(np.int64), units.bank_t - offsets[i, 1]


def split_phones(conn, split: str) -> dict[str, np.ndarray]:
    """The phones of every take of ``split`` (take_id, phone, phone_class, start_s, end_s)."""
    return frames_io.split_phones(conn, split)


def predict_window(model, ph: dict, take: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """phone_window predictions for frames of several takes (each from its own phones)."""
    from avdb.select.phone_window import predict_phone_window

    out = np.full((len(take), 15), np.nan)
    for k in np.unique(take):
        m, p = take == k, ph["take_id"] == k
        out[m] = predict_phone_window(model, ph["phone"][p], ph["phone_class"][p], ph["start_s"][p],
                                      ph["end_s"][p], t_s[m])
    return out


def fit_window_baseline(conn, units: UnitTable, cfg: EvalConfig, store: Store | None = None):
    """phone_window fitted on the training units' frames; with ``window_model='auto'`` both a
    ridge and an MLP, keeping the one with the higher validation CC (recorded validation frames
    only). Returns (model, {"model": kind, "validation_cc": {kind: cc}}). Fitted once per training
    split and validation frames: kept in the store's statistics cache (a later ``avdb evaluate``
    reads it instead of refitting, ~10 s on the demo) and memoised on ``store`` (a demo evaluates
    several runs)."""
    from avdb.select.phone_window import from_arrays, to_arrays
    from avdb.store.units_io import training_state

    stat = f"phone_window_baseline:{cfg.window_context}:{cfg.window_model}:{cfg.window_lambda:g}"
    state = f"{units.state}|{training_state(conn, 'validation')}"

    def load_or_fit():
        stored = stats.get(conn, stat, state)
        if stored is not None:
            return from_arrays(stored["model"]), stored["info"]
        fit = _fit_window_baseline(conn, units, cfg)
        stats.put(conn, stat, state, {"model": to_arrays(fit[0]), "info": fit[1]})
        return fit

    return store.memoised(stat, state, load_or_fit) if store is not None else load_or_fit()


GUIDE_CONTEXT, GUIDE_FPS = 7, 75.0     # fit_phone_window's defaults, which the guide's fit uses


def _fit_window_baseline(conn, units: UnitTable, cfg: EvalConfig):
    from avdb.select.phone_window import fit_phone_window

    off = np.array([units.take_offset[int(t)] for t in units.take_id])
    kinds = ("ridge", "mlp") if cfg.window_model == "auto" else (cfg.window_model,)

    def fit(kind: str):
        def make():
            return fit_phone_window(units.phone, units.phone_class, units.start_s + off, units.end_s + off,
                                    units.bank_t, units.bank, context=cfg.window_context, kind=kind,
                                    lam=cfg.window_lambda)

        if kind != "mlp" or cfg.window_context != GUIDE_CONTEXT:
            return make()
        # the very fit of the phone_window guide (avdb.select.trajectory.fit_window_model: the same
        # units, context, fps and seed), kept under the guide's key: fitted once for both
        from avdb.select.phone_window import from_arrays, to_arrays
        from avdb.select.trajectory import window_stat_key
        from avdb.synthesis.derived import derived_in

        return derived_in(conn, window_stat_key("mlp", GUIDE_FPS), str(units.state), make,
                          to_json=to_arrays, from_json=from_arrays)

    models = {k: fit(k) for k in kinds}
    if len(models) == 1:
        return models[kinds[0]], {"model": kinds[0]}
    rec = frames_io.recorded_frames(conn, split="validation")
    if not len(rec["t_s"]):
        return models["ridge"], {"model": "ridge"}
    R = np.column_stack([rec[c] for c in FAP_COLUMNS])
    ph = split_phones(conn, "validation")
    take = rec["take_id"].astype(np.int64)
    scores = {k: nanmean(cc(predict_window(m, ph, take, rec["t_s"]), R)) for k, m in models.items()}
    best = max(scores, key=lambda k: (scores[k], k == "ridge"))
    return models[best], {"model": best, "validation_cc": scores}


class Baselines:
    """The baselines, fitted once on the training split."""

    def __init__(self, conn, units: UnitTable, cfg: EvalConfig, store: Store | None = None):
        from avdb.select.concatenate import sample_bank

        self.cfg = cfg
        self.window, self.window_info = (fit_window_baseline(conn, units, cfg, store)
                                         if "phone_window" in cfg.baselines else (None, {}))
        kt = bl.knot_times(units.start_s, units.end_s)
        glob = kt + np.array([units.take_offset[int(t)] for t in units.take_id])[:, None]
        traj = sample_bank(units.bank_t, units.bank, glob.reshape(-1)).reshape(len(units), bl.KNOTS, -1)
        self.phone_mean = bl.fit_phone_mean(units.phone.astype(str), units.phone_class.astype(str), traj)
        self.train_mfcc = mfcc_by_take(conn, split="train")
        take, t_s = bank_frames(units)
        self.train_faps = units.bank.astype(float)
        rng = np.random.default_rng(0)
        sub = np.sort(rng.choice(len(take), size=min(len(take), 60000), replace=False))
        fk = frame_features(self.train_mfcc, take[sub], t_s[sub], cfg.knn_context)
        self.knn = bl.fit_frame_knn(fk, self.train_faps[sub], k=cfg.knn_k)
        fr = frame_features(self.train_mfcc, take, t_s, cfg.ridge_context)
        self.ridge = bl.fit_ridge(fr, self.train_faps, lam=cfg.ridge_lambda)

    def predict(self, conn, split: str, frames: SplitFrames) -> dict[str, np.ndarray]:
        mfcc = mfcc_by_take(conn, split=split)
        ph = split_phones(conn, split)
        out = {"phone_mean": np.zeros_like(frames.recorded)}
        if self.window is not None:
            out["phone_window"] = predict_window(self.window, ph, frames.take, frames.t_s)
        for k in np.unique(frames.take):
            m, p = frames.take == k, ph["take_id"] == k
            out["phone_mean"][m] = bl.predict_phone_mean(self.phone_mean, ph["phone"][p], ph["phone_class"][p],
                                                         ph["start_s"][p], ph["end_s"][p], frames.t_s[m])
        out["frame_knn"] = bl.predict_frame_knn(
            self.knn, frame_features(mfcc, frames.take, frames.t_s, self.cfg.knn_context))
        out["ridge_context"] = bl.predict_ridge(
            self.ridge, frame_features(mfcc, frames.take, frames.t_s, self.cfg.ridge_context))
        out["train_mean"] = bl.predict_train_mean(self.train_faps, len(frames.take))
        for k in out:
            out[k][:, np.isnan(frames.recorded).all(axis=0)] = np.nan
        return out


def score(synth: np.ndarray, recorded: np.ndarray, take: np.ndarray) -> dict:
    """CC per FAP and mean, mean per-take CC, RMSE — full precision (round only to print)."""
    c, r, tm = cc(synth, recorded), rmse(synth, recorded), take_mean_cc(synth, recorded, take)
    key = [str(f) for f in FAP_IDS]
    fin = lambda v: None if not np.isfinite(v) else float(v)  # noqa: E731
    return {"cc": {k: fin(v) for k, v in zip(key, c)}, "cc_mean": fin(nanmean(c)),
            "cc_take_mean": fin(nanmean(tm)), "rmse": {k: fin(v) for k, v in zip(key, r)},
            "rmse_mean": fin(nanmean(r))}


def evaluate_run(store: Store, run: str | None = None, *, cfg: EvalConfig = EvalConfig(),
                 baselines: bool = True, progress=None) -> dict:
    """Evaluate run ``run`` (default: the newest) on every split it synthesized; store and return.

    ``baselines=False`` scores the run alone (sweeps and ablations). ``progress(stage, done,
    total)`` hears the baselines' training and each split scored."""
    from avdb.progress import report
    with store.begin() as conn:
        row = runs_io.run_row(conn, run)
        rid = int(row["id"])
        per_split = {sp: fr for sp in EVAL_SPLITS if (fr := split_frames(conn, rid, sp)) is not None}
        if not per_split:
            raise StoreError(f"run {row['name']!r} has no validation or test frames — "
                             "run `avdb synth --split validation` (and test) first")
        if baselines:
            report(progress, "training the baselines", 0, 0)
        base = _baselines(store, conn, cfg) if baselines else None
        result = {"run": row["name"], "config": json.loads(row["config_json"]), "splits": {}, "baselines": {}}
        result["unit_share"] = 1.0 - float(result["config"].get("guide_blend", 0.0) or 0.0)   # select.methods.unit_share
        if base is not None and base.window_info:
            result["baseline_models"] = {"phone_window": base.window_info}
        runs_io.clear_evaluations(conn, rid)
        for k, (sp, fr) in enumerate(per_split.items()):
            report(progress, "scoring the run and the baselines", k, len(per_split))
            ph = split_phones(conn, sp)
            tk = frames_io.split_takes(conn, sp)
            spk = {int(i): str(n) for i, n in zip(tk["id"], tk["speaker"])}
            levels = closed_levels(fr.recorded, fr.take, fr.t_s, ph["take_id"], ph["phone"], ph["start_s"],
                                   ph["end_s"], spk)          # each speaker's closed lips, from the recording
            s = score(fr.synth, fr.recorded, fr.take)
            p = perceptual(fr.synth, fr.recorded, fr.take, fr.t_s, ph, speaker_of_take=spk, levels=levels)
            held = int(len(np.unique(fr.take)))
            result["splits"][sp] = {"takes": held, "frames": int(len(fr.take)), **s, "perceptual": p}
            if held < len(tk["id"]):             # e.g. `avdb split` moved takes after the run was made
                method = result["config"].get("method", "avdb")
                result.setdefault("warnings", []).append(
                    f"run {row['name']!r} holds {held} of the {sp} split's {len(tk['id'])} takes, so its {sp} "
                    f"scores leave {len(tk['id']) - held} out — `avdb synth --split {sp} --run {row['name']} "
                    f"--method {method}` synthesizes them (with that method's settings now: if they changed, "
                    "the run is made anew)")
            save_scores(conn, rid, sp, "run", s, len(fr.take))
            runs_io.save_perceptual(conn, rid, sp, "run", p)
            for name, b in (_baseline_scores(store, conn, base, sp, fr, ph, spk, levels).items() if base else ()):
                if name != "train_mean":
                    runs_io.save_perceptual(conn, rid, sp, name, b["perceptual"])
                result["baselines"].setdefault(name, {})[sp] = b
                save_scores(conn, rid, sp, name, b, len(fr.take))
    return result



# -- the baselines of a run's evaluation: the same for every run of a store (issue 26) -----------------
def _baselines(store: Store, conn, cfg: EvalConfig) -> Baselines:
    """The baselines fitted on the training split, once per training content, validation content and
    ``cfg`` in this process (a demo evaluates several runs of one store)."""
    from avdb.store.db import raw
    from avdb.store.units_io import content_fingerprint

    state = "|".join(content_fingerprint(raw(conn), split=sp) for sp in ("train", "validation"))

    def fit() -> Baselines:
        units = load_units(conn, split="train")
        if not len(units.take_id):
            from avdb.select.lockstep import NO_UNITS

            raise StoreError(NO_UNITS)          # (the baselines are fitted on the training units)
        return Baselines(conn, units, cfg, store)

    return store.memoised(f"baselines:{cfg!r}", state, fit)


def _baseline_scores(store: Store, conn, base: Baselines, sp: str, fr: SplitFrames, ph: dict,
                     speaker_of_take: dict[int, str], levels) -> dict[str, dict]:
    """Every baseline's scores (and perceptual measures) on split ``sp``: predictions depend on the
    training data and the split's recorded data only, never on the run, so they are computed once per
    fitted ``base``, split content and frame grid in this process (copies returned)."""
    import copy
    import hashlib

    from avdb.store.db import raw
    from avdb.store.units_io import content_fingerprint

    grid = hashlib.sha1(np.ascontiguousarray(fr.take).tobytes() + np.ascontiguousarray(fr.t_s).tobytes()).hexdigest()
    state = f"{id(base)}|{content_fingerprint(raw(conn), split=sp)}|{grid}"

    def make() -> dict[str, dict]:
        out = {}
        for name, pred in base.predict(conn, sp, fr).items():
            if name != "train_mean" and name not in base.cfg.baselines:
                continue
            b = score(pred, fr.recorded, fr.take)
            if name != "train_mean":
                b["perceptual"] = perceptual(pred, fr.recorded, fr.take, fr.t_s, ph, speaker_of_take=speaker_of_take,
                                             levels=levels)
            out[name] = b
        return out

    return copy.deepcopy(store.memoised(f"baseline_scores:{sp}", state, make))
