"""``avdb synth``: animate new speech, or every take of a split, from the training units.

Stages: build the :class:`Selector` once (training units + cost scales, cached) → targets of
each utterance (phones + MFCC thirds) → one batched SQL pre-filter → select per utterance →
store the run (config, chosen units with their costs, frames).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sqlalchemy as sa

from avdb.config import ImportConfig, MfccConfig, SelectConfig, to_dict
from avdb.corpus.phones import is_vowel, normalise_phone, phone_class
from avdb.errors import AvdbError, InputError, StoreError
from avdb.featurize.units import acoustic_vectors
from avdb.select.prefilter import prefilter
from avdb.select.scales import cost_scales
from avdb.select.selector import Scales, Selection, Selector, Targets
from avdb.store import runs_io
from avdb.store.db import Store, fetch_arrays
from avdb.store.units_io import load_units


def make_targets(phones: list[str], start_s, end_s, mfcc_t: np.ndarray, mfcc: np.ndarray) -> Targets:
    """Targets from normalised phones, their intervals and the input's CMS MFCCs."""
    start_s, end_s = np.asarray(start_s, float), np.asarray(end_s, float)
    return Targets(np.array(phones, dtype=object), np.array([phone_class(p) for p in phones], dtype=object),
                   np.array([is_vowel(p) for p in phones], bool), start_s, end_s,
                   acoustic_vectors(mfcc_t, mfcc, start_s, end_s))


def build_selector(conn: sa.Connection, cfg: SelectConfig) -> Selector:
    """Training units and cost scales (scales cached in the store until the split changes)."""
    units = load_units(conn, split="train")
    if len(units) == 0:
        raise StoreError("the store has no training units — import sessions and run `avdb split` "
                         "(or mark takes 'train' in takes.tsv) first")
    key = "cost_scales:" + json.dumps([cfg.context_weights, cfg.edge_penalty])
    sc = runs_io.cached_stat(conn, key, units.state)
    if sc is None:
        sc = cost_scales(units, cfg)
        runs_io.put_stat(conn, key, units.state, sc)
    return Selector(units, Scales(sc["s_a"], sc["s_v"], sc["d_med"]), cfg)


def candidates(conn: sa.Connection, sel: Selector, batch: list[Targets]):
    """One pre-filter query for a batch of utterances → per utterance (target, row, backoff)."""
    u = sel.units
    have_phone = set(u.phone.tolist())
    have_class = set(u.phone_class.tolist())
    cols: dict[str, list] = {k: [] for k in ("q", "phone", "phone_class", "prev_phone", "next_phone",
                                              "prev_class", "next_class", "level")}
    where = []
    q = 0
    for k, t in enumerate(batch):
        n = len(t)
        for j in range(n):
            cols["q"].append(q)
            cols["phone"].append(t.phone[j])
            cols["phone_class"].append(t.phone_class[j])
            cols["prev_phone"].append(t.phone[j - 1] if j else None)
            cols["next_phone"].append(t.phone[j + 1] if j + 1 < n else None)
            cols["prev_class"].append(t.phone_class[j - 1] if j else None)
            cols["next_class"].append(t.phone_class[j + 1] if j + 1 < n else None)
            cols["level"].append(0 if t.phone[j] in have_phone else 1 if t.phone_class[j] in have_class else 2)
            where.append((k, j))
            q += 1
    arrays = {k: np.array(v, dtype=object if k not in ("q", "level") else np.int64) for k, v in cols.items()}
    limit = None if sel.cfg.brute_force else sel.cfg.prefilter
    res = prefilter(conn, arrays, limit=limit)
    row_of = np.full(int(u.id.max()) + 1, -1, dtype=np.int64)
    row_of[u.id] = np.arange(len(u))
    qk = np.array([w[0] for w in where])
    qj = np.array([w[1] for w in where])
    rq = res["q"].astype(np.int64)
    out = []
    for k in range(len(batch)):
        m = qk[rq] == k
        out.append((qj[rq[m]], row_of[res["id"][m].astype(np.int64)], res["backoff"][m].astype(np.int64)))
    levels = arrays["level"]
    return out, int((levels > 0).sum())


@dataclass(frozen=True)
class SplitResult:
    run: str
    run_id: int
    takes: int
    speech_s: float
    backoff_targets: int
    seconds: float


def split_targets(conn, split: str) -> list[tuple[int, str, Targets, np.ndarray]]:
    """(take id, name, targets, recorded frame times) for every take of ``split``."""
    takes = fetch_arrays(conn, "SELECT id, name FROM takes WHERE split = ? ORDER BY id", (split,))
    if not len(takes["id"]):
        raise StoreError(f"no takes in split {split!r} — run `avdb split` first")
    ids = ",".join(str(int(i)) for i in takes["id"])
    ph = fetch_arrays(conn, f"SELECT take_id, phone, start_s, end_s FROM phones WHERE take_id IN ({ids}) ORDER BY take_id, idx")
    mf = fetch_arrays(conn, f"SELECT * FROM mfcc_frames WHERE take_id IN ({ids}) ORDER BY take_id, frame")
    fr = fetch_arrays(conn, f"SELECT take_id, t_s FROM fap_frames WHERE take_id IN ({ids}) ORDER BY take_id, frame")
    from avdb.config import MFCC_COLUMNS

    mat = np.column_stack([mf[c] for c in MFCC_COLUMNS])
    out = []
    for tid, name in zip(takes["id"], takes["name"]):
        p = ph["take_id"] == tid
        m = mf["take_id"] == tid
        f = fr["take_id"] == tid
        t = make_targets(list(ph["phone"][p]), ph["start_s"][p], ph["end_s"][p], mf["t_s"][m], mat[m])
        out.append((int(tid), str(name), t, fr["t_s"][f]))
    return out


def synth_split(store: Store, split: str, *, run: str | None = None,
                cfg: SelectConfig = SelectConfig(), progress=None) -> SplitResult:
    """Synthesize every take of ``split`` from training units; store it as run ``run``."""
    import time

    if split not in ("validation", "test", "train"):
        raise AvdbError(f"--split {split!r}: use validation or test")
    run = run or f"{cfg.method}"
    t0 = time.perf_counter()
    with store.begin() as conn:
        sel = build_selector(conn, cfg)
        items = split_targets(conn, split)
        cands, n_backoff = candidates(conn, sel, [t for _, _, t, _ in items])
        run_id = _run_for(conn, run, split, cfg)
        speech = 0.0
        for (tid, name, targets, times), (ct, cr, cb) in zip(items, cands):
            if split == "train":   # never let a take pick its own units
                keep = sel.units.take_id[cr] != tid
                ct, cr, cb = ct[keep], cr[keep], cb[keep]
            result = sel.select(targets, ct, cr, cb, times)
            runs_io.save_take(conn, run_id, tid, result, times, targets)
            speech += float(targets.end_s[-1] - targets.start_s[0])
            if progress:
                progress(name)
        log = _merge_log(conn, run_id, split, {"takes": len(items), "backoff_targets": n_backoff,
                                                "speech_s": speech})
        runs_io.set_run_log(conn, run_id, log)
    return SplitResult(run, run_id, len(items), speech, n_backoff, time.perf_counter() - t0)


def _run_for(conn, run: str, split: str, cfg: SelectConfig) -> int:
    """Reuse run ``run`` when it has the same config (adding this split), else start it anew."""
    row = conn.execute(sa.text("SELECT id, config_json FROM synth_runs WHERE name = :n"), {"n": run}).first()
    cfg_json = json.dumps(to_dict(cfg), sort_keys=True)
    if row and row[1] == cfg_json:
        rid = int(row[0])
        conn.execute(sa.text("DELETE FROM synth_units WHERE run_id = :r AND take_id IN "
                             "(SELECT id FROM takes WHERE split = :s)"), {"r": rid, "s": split})
        conn.execute(sa.text("DELETE FROM synth_frames WHERE run_id = :r AND take_id IN "
                             "(SELECT id FROM takes WHERE split = :s)"), {"r": rid, "s": split})
        conn.execute(sa.text("DELETE FROM evaluations WHERE run_id = :r"), {"r": rid})
        return rid
    return runs_io.create_run(conn, run, split, cfg_json)


def _merge_log(conn, run_id: int, split: str, entry: dict) -> dict:
    row = conn.execute(sa.text("SELECT log_json FROM synth_runs WHERE id = :r"), {"r": run_id}).first()
    log = json.loads(row[0] or "{}")
    log.setdefault("splits", {})[split] = entry
    return log


@dataclass(frozen=True)
class FileResult:
    times: np.ndarray
    selection: Selection
    targets: Targets
    backoff_targets: int
    source_rate: int
    units: object


def read_input_labels(labels: str | Path, duration_s: float, *, tier: str = "phones",
                      cfg: ImportConfig = ImportConfig()):
    from avdb.corpus.labels import read_textgrid, validate_tier

    lf = read_textgrid(labels)
    name = tier if tier in lf.tiers or tier.lower() in {k.lower() for k in lf.tiers} else None
    if name is None:
        # fall back to the only / first interval tier when there is no "phones" tier
        if len(lf.tiers) == 1:
            name = next(iter(lf.tiers))
    phones = lf.tier(name or tier)
    validate_tier(str(labels), name or tier, phones, tolerance_s=cfg.tolerance_s)
    if phones[0].start_s > cfg.label_overrun_s or phones[-1].end_s < duration_s - cfg.label_overrun_s \
            or phones[-1].end_s > duration_s + cfg.label_overrun_s:
        raise InputError(labels, f"phones cover {phones[0].start_s:.3f}–{phones[-1].end_s:.3f} s but the "
                         f"audio lasts {duration_s:.3f} s", where=f"tier {name or tier!r}",
                         fix="label the whole recording (silences as 'sil') with this audio")
    return phones


def synth_file(store: Store, audio: str | Path, labels: str | Path, *, cfg: SelectConfig = SelectConfig(),
               tier: str = "phones", phones=None) -> FileResult:
    """Animate one new recording (any sample rate: it is resampled to 16 kHz)."""
    from avdb.corpus.audio import read_wav
    from avdb.featurize.mfcc import cepstral_mean_subtraction, mfcc

    wav = read_wav(audio)
    if phones is None:
        phones = read_input_labels(labels, wav.duration_s, tier=tier)
    names = [normalise_phone(iv.label) for iv in phones]
    mt, mc = mfcc(wav.samples, cfg=MfccConfig())
    targets = make_targets(names, [iv.start_s for iv in phones], [iv.end_s for iv in phones], mt,
                           cepstral_mean_subtraction(mc))
    n = int(np.floor(wav.duration_s * cfg.fps)) + 1
    times = np.arange(n) / cfg.fps
    with store.begin() as conn:
        sel = build_selector(conn, cfg)
        (c,), n_backoff = candidates(conn, sel, [targets])
    result = sel.select(targets, *c, times)
    return FileResult(times, result, targets, n_backoff, wav.source_rate, sel.units)


