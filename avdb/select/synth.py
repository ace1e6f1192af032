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

from avdb.config import ImportConfig, SelectConfig, to_dict
from avdb.corpus.phones import is_vowel, normalise_phone, phone_class
from avdb.errors import AvdbError, InputError, StoreError
from avdb.featurize.units import acoustic_vectors
from avdb.select.prefilter import prefilter
from avdb.select.scales import cost_scales
from avdb.select.selector import Batch, Scales, Selection, Selector, Targets
from avdb.store import runs_io
from avdb.store.db import Store, fetch_arrays
from avdb.store.frames_io import mfcc_by_take, phones_by_take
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
    sel = Selector(units, Scales(sc["s_a"], sc["s_v"], sc["d_med"]), cfg)
    if cfg.guide_window:            # the phone_window guide: fitted once per training split, kept in the store
        from avdb.select.trajectory import load_window_model, save_window_model

        if not load_window_model(conn, units, cfg.window_model, cfg.fps):
            sel.guide                                              # noqa: B018 (fits it)
            save_window_model(conn, units, cfg.window_model, cfg.fps)
    return sel


def candidates(conn: sa.Connection, sel: Selector, b: Batch):
    """Pre-filtered candidates of a stacked batch: (q, unit row, backoff), ordered by q.

    One SQL query for the whole batch; with ``brute_force`` every same-phone unit instead."""
    if sel.cfg.brute_force:
        return sel.all_candidates(b)
    res = prefilter(conn, sel.prefilter_targets(b), sel.tiers, limit=sel.cfg.prefilter)
    q = res["q"].astype(np.int64)
    return q, res["row"].astype(np.int64), b.level[q].astype(np.int64)


def select_batch(conn: sa.Connection, sel: Selector, targets: list[Targets], times: list[np.ndarray],
                 *, exclude_takes: list[int] | None = None, chunk: int = 48) -> list[Selection]:
    """Select units for many utterances: one pre-filter query and one lock-step search per chunk.

    exclude_takes : per utterance, a take whose own units must not be candidates (or None).
    Brute force runs one utterance at a time (its lattices are large)."""
    size = 1 if sel.cfg.brute_force else chunk
    out: list[Selection] = []
    for a in range(0, len(targets), size):
        part = targets[a:a + size]
        b = sel.stack(part)
        q, row, backoff = candidates(conn, sel, b)
        if exclude_takes is not None:
            own = np.array([-1 if t is None else t for t in exclude_takes[a:a + size]])
            keep = sel.units.take_id[row] != own[b.utt[q]]
            q, row, backoff = q[keep], row[keep], backoff[keep]
        out.extend(sel.select(part, q, row, backoff, times[a:a + size], stacked=b))
    return out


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
    phones = phones_by_take(conn, "t.split = ?", (split,))
    mfcc = mfcc_by_take(conn, "t.split = ?", (split,))
    fr = fetch_arrays(conn, "SELECT f.take_id, f.t_s FROM fap_frames f JOIN takes t ON t.id = f.take_id "
                      "WHERE t.split = ? ORDER BY f.take_id, f.frame", (split,))
    out = []
    for tid, name in zip(takes["id"].astype(int), takes["name"]):
        ph, (mt, mc) = phones[tid], mfcc[tid]
        t = make_targets([p for p, _, _ in ph], [a for _, a, _ in ph], [b for _, _, b in ph], mt, mc)
        out.append((int(tid), str(name), t, fr["t_s"][fr["take_id"] == tid]))
    return out


def synth_split(store: Store, split: str, *, run: str | None = None,
                cfg: SelectConfig = SelectConfig(), progress=None, kind: str = "user",
                log: dict | None = None) -> SplitResult:
    """Synthesize every take of ``split`` from training units; store it as run ``run``.

    Each take is rendered on its own recorded frame times (so evaluation never resamples).
    kind : 'user' (default), or 'sweep' / 'ablation' / 'tune' (never picked as the default run);
    log : extra entries for the run's log (e.g. the swept key and value)."""
    import time

    if split not in ("validation", "test", "train"):
        raise AvdbError(f"--split {split!r}: use validation or test")
    run = run or f"{cfg.method}"
    t0 = time.perf_counter()
    with store.begin() as conn:
        sel = selector_for(conn, store, cfg)
        items = split_targets(conn, split)
        targets = [t for _, _, t, _ in items]
        times = [tm for _, _, _, tm in items]
        exclude = [tid for tid, _, _, _ in items] if split == "train" else None
        results = select_batch(conn, sel, targets, times, exclude_takes=exclude)
        run_id = _run_for(conn, run, split, cfg, kind=kind, log=log)
        runs_io.save_takes(conn, run_id, [tid for tid, _, _, _ in items], results, times, targets)
        speech = float(sum(t.end_s[-1] - t.start_s[0] for t in targets))
        n_backoff = int(sum((r.backoff > 0).sum() for r in results))
        log = _merge_log(conn, run_id, split, {"takes": len(items), "backoff_targets": n_backoff,
                                                "speech_s": speech})
        runs_io.set_run_log(conn, run_id, log)
    if progress:
        progress(len(items))
    return SplitResult(run, run_id, len(items), speech, n_backoff, time.perf_counter() - t0)


_SELECTORS: dict = {}


def selector_for(conn: sa.Connection, store: Store, cfg: SelectConfig) -> Selector:
    """A warm :class:`Selector` for this store's current training split (cached in-process)."""
    from avdb.config import to_json
    from avdb.store.units_io import training_state

    key = (str(store.path), training_state(conn), to_json(cfg))
    if key not in _SELECTORS:
        _SELECTORS.clear()
        _SELECTORS[key] = build_selector(conn, cfg)
    return _SELECTORS[key]


def _run_for(conn, run: str, split: str, cfg: SelectConfig, *, kind: str = "user", log: dict | None = None) -> int:
    """Reuse run ``run`` when it has the same config and kind (adding this split), else start it anew."""
    return runs_io.reuse_or_create_run(conn, run, split, json.dumps(to_dict(cfg), sort_keys=True), kind=kind, log=log)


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
    # a file with a single interval tier needs no tier name; otherwise the tier is looked up by name
    name = next(iter(lf.tiers)) if len(lf.tiers) == 1 and lf.tier(tier, required=False) is None else tier
    phones = lf.tier(name)
    validate_tier(str(labels), name, phones, tolerance_s=cfg.tolerance_s)
    if phones[0].start_s > cfg.label_overrun_s or phones[-1].end_s < duration_s - cfg.label_overrun_s \
            or phones[-1].end_s > duration_s + cfg.label_overrun_s:
        raise InputError(labels, f"phones cover {phones[0].start_s:.3f}–{phones[-1].end_s:.3f} s but the "
                         f"audio lasts {duration_s:.3f} s", where=f"tier {name!r}",
                         fix="label the whole recording (silences as 'sil') with this audio")
    return phones


def synth_file(store: Store, audio: str | Path, labels: str | Path, *, cfg: SelectConfig = SelectConfig(),
               tier: str = "phones", phones=None) -> FileResult:
    """Animate one new recording (any sample rate: it is resampled to 16 kHz)."""
    from avdb.corpus.audio import read_wav
    from avdb.featurize.mfcc import take_mfcc

    wav = read_wav(audio)
    if phones is None:
        phones = read_input_labels(labels, wav.duration_s, tier=tier)
    names = [normalise_phone(iv.label) for iv in phones]
    mt, mc = take_mfcc(wav.samples)
    targets = make_targets(names, [iv.start_s for iv in phones], [iv.end_s for iv in phones], mt, mc)
    n = int(np.floor(wav.duration_s * cfg.fps)) + 1
    times = np.arange(n) / cfg.fps
    with store.begin() as conn:
        sel = selector_for(conn, store, cfg)
        (result,) = select_batch(conn, sel, [targets], [times])
    n_backoff = int((result.backoff > 0).sum())
    return FileResult(times, result, targets, n_backoff, wav.source_rate, sel.units)


