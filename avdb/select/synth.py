"""``avdb synth``: animate new speech, or every take of a split, from the training units.

:class:`Synthesizer` holds the warm :class:`Selector` of one store and configuration: built once
per command, or loaded from the store's selector cache when the content fingerprint of the
training data still matches (a new process then skips the build). Stages: targets of each
utterance (phones + MFCC thirds) → one batched SQL pre-filter → lock-step selection → output.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from avdb.config import ImportConfig, SelectConfig, to_dict
from avdb.corpus.phones import is_vowel, normalise_phone, phone_class
from avdb.errors import AvdbError, InputError, StoreError
from avdb.featurize.units import acoustic_vectors
from avdb.select.scales import cost_scales
from avdb.select.selector import Scales, Selection, Selector, Targets
from avdb.store.db import fetch_arrays

if TYPE_CHECKING:                     # SQLAlchemy loads only where a command writes (not one-file synth)
    import sqlalchemy as sa

    from avdb.store.db import Store

CHUNK = 48        # utterances per lock-step batch (one pre-filter query, one search)
NO_UNITS = ("the store has no training units — import sessions and run `avdb split` "
            "(or mark takes 'train' in takes.tsv) first")
CACHE_VERSION = 3  # bump when the selector's stored arrays change meaning


def make_targets(phones: list[str], start_s, end_s, mfcc_t: np.ndarray, mfcc: np.ndarray) -> Targets:
    """Targets from normalised phones, their intervals and the input's CMS MFCCs."""
    start_s, end_s = np.asarray(start_s, float), np.asarray(end_s, float)
    return Targets(np.array(phones, dtype=object), np.array([phone_class(p) for p in phones], dtype=object),
                   np.array([is_vowel(p) for p in phones], bool), start_s, end_s,
                   acoustic_vectors(mfcc_t, mfcc, start_s, end_s))


def build_selector(conn: sa.Connection, cfg: SelectConfig, *, speaker: str | None = None,
                   state: str | None = None) -> Selector:
    """Training units (of one speaker, or all) and cost scales, built from the store's tables."""
    from avdb.store.units_io import load_units

    units = load_units(conn, split="train", speaker=speaker, state=state)
    if len(units) == 0:
        who = f" of speaker {speaker!r}" if speaker else ""
        raise StoreError(NO_UNITS.replace("training units", f"training units{who}"))
    sc = cost_scales(units, cfg)
    return Selector(units, Scales(sc["s_a"], sc["s_v"], sc["d_med"]), cfg)


def select_batch(sel: Selector, targets: list[Targets], times: list[np.ndarray], *,
                 exclude_takes: list[int | None] | None = None, chunk: int = CHUNK) -> list[Selection]:
    """Select units for many utterances: one pre-filter query and one lock-step search per chunk of
    ``chunk`` utterances (in order, so the chunks — and the numbers — never depend on who runs them).

    exclude_takes : per utterance, a take whose own units must not be candidates (or None).
    Brute force runs one utterance at a time (its lattices are large)."""
    size = 1 if sel.cfg.brute_force else chunk
    out: list[Selection] = []
    with one_blas_thread():
        _select_chunks(sel, targets, times, exclude_takes, size, out)
    return out


def one_blas_thread():
    """BLAS on one thread: selection's matrices are small, and OpenBLAS threads competing with
    DuckDB's (and other processes') cost a 271-frame solve 0.3 s instead of 1 ms (measured)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1, user_api="blas")


def _select_chunks(sel: Selector, targets, times, exclude_takes, size: int, out: list) -> None:
    for a in range(0, len(targets), size):
        part = targets[a:a + size]
        b = sel.stack(part)
        c = sel.candidates(b)
        if exclude_takes is not None:
            own = np.array([-1 if t is None else t for t in exclude_takes[a:a + size]])
            c = c.take(sel.units.take_id[c.row] != own[b.utt[c.q]])
        out.extend(sel.select(part, c, times[a:a + size], stacked=b))


@dataclass(frozen=True)
class SplitItem:
    """One take of a split to synthesize: its targets and its own recorded frame times."""

    take_id: int
    name: str
    speaker: str
    targets: Targets
    times: np.ndarray


@dataclass(frozen=True)
class SplitResult:
    run: str
    run_id: int
    takes: int
    speech_s: float
    backoff_targets: int
    seconds: float
    unit_speakers: dict[str, int]     # speaker → chosen units


@dataclass(frozen=True)
class FileResult:
    times: np.ndarray
    selection: Selection
    targets: Targets
    backoff_targets: int
    source_rate: int
    units: object
    unit_speakers: dict[str, int]     # speaker → chosen units
    take_names: dict[int, str] | None = None   # training take id → name


def split_items(conn, split: str) -> list[SplitItem]:
    """Every take of ``split`` with its targets and recorded frame times."""
    from avdb.store.frames_io import mfcc_by_take, phones_by_take

    takes = fetch_arrays(conn, "SELECT t.id, t.name, sp.name AS speaker FROM takes t JOIN sessions s "
                         "ON s.id = t.session_id JOIN speakers sp ON sp.id = s.speaker_id "
                         "WHERE t.split = ? ORDER BY t.id", (split,))
    if not len(takes["id"]):
        raise StoreError(f"no takes in split {split!r} — run `avdb split` first")
    phones = phones_by_take(conn, "t.split = ?", (split,))
    mfcc = mfcc_by_take(conn, "t.split = ?", (split,))
    fr = fetch_arrays(conn, "SELECT f.take_id, f.t_s FROM fap_frames f JOIN takes t ON t.id = f.take_id "
                      "WHERE t.split = ? ORDER BY f.take_id, f.frame", (split,))
    bounds = np.searchsorted(fr["take_id"], np.r_[takes["id"], np.inf])
    out = []
    for k, (tid, name, spk) in enumerate(zip(takes["id"].astype(int), takes["name"], takes["speaker"])):
        ph, (mt, mc) = phones[tid], mfcc[tid]
        t = make_targets([p for p, _, _ in ph], [a for _, a, _ in ph], [b for _, _, b in ph], mt, mc)
        out.append(SplitItem(int(tid), str(name), str(spk), t, fr["t_s"][bounds[k]:bounds[k + 1]]))
    return out


def cache_key(cfg: SelectConfig, speaker: str | None) -> str:
    """What a stored selector depends on besides the training data: the pre-filter's cap and the
    cost-scale settings (α, candidates and the levers are applied at selection time)."""
    return "selector:" + json.dumps([CACHE_VERSION, speaker, cfg.prefilter, list(cfg.context_weights),
                                     cfg.edge_penalty])


class Synthesizer:
    """The warm selector(s) of one store and configuration — build once per command.

    speaker : ``None`` — split synthesis uses each take's own speaker's units when that speaker has
    training units (else everyone's), file synthesis everyone's; ``"all"`` — everyone's; a name —
    that speaker's only.
    persist : save a selector built here in the store's selector cache (a later process loads it).
    """

    def __init__(self, store: Store, cfg: SelectConfig = SelectConfig(), *, speaker: str | None = None,
                 persist: bool = True, progress=None):
        self.store, self.cfg, self.speaker, self.persist = store, cfg, speaker, persist
        self.progress = progress       # told of the one-time phone_window fit (avdb/progress.py)
        self._selectors: dict[str | None, Selector] = {}
        self._basis = None
        from avdb.store.units_io import train_takes, unit_speakers

        with store.read() as duck:                       # plain DuckDB: no SQLAlchemy on this path
            self.speakers = unit_speakers(duck)             # speaker → training units
            takes = train_takes(duck)
        self.take_speaker = {k: v[1] for k, v in takes.items()}
        self.take_names = {k: v[0] for k, v in takes.items()}
        if speaker not in (None, "all") and speaker not in self.speakers:
            raise StoreError(f"--speaker {speaker!r}: no training units of that speaker; speakers with "
                             f"training units: {', '.join(self.speakers) or 'none'}")

    # -- selectors -------------------------------------------------------------------------------
    def scope(self, own: str | None = None) -> str | None:
        """The units an utterance of speaker ``own`` is built from: a speaker name, or None (all)."""
        if self.speaker == "all":
            return None
        if self.speaker is not None:
            return self.speaker
        return own if own in self.speakers and len(self.speakers) > 1 else None

    def selector(self, scope: str | None = None) -> Selector:
        """The selector of ``scope`` (None: every speaker), loaded from the cache or built (and saved)."""
        if scope in self._selectors:
            return self._selectors[scope]
        from avdb.store.cache_io import load_arrays, save_arrays
        from avdb.store.units_io import content_fingerprint

        key = cache_key(self.cfg, scope)
        with self.store.read() as duck:
            fp = content_fingerprint(duck, speaker=scope)
        arrays = load_arrays(self.store.path, key, fp)
        sel = None
        if arrays is not None:
            try:
                sel = Selector.from_arrays(arrays, self.cfg, state=fp)
                self._basis_from(arrays)
            except (KeyError, ValueError, TypeError):
                sel = None                  # a cache file of another layout: rebuild it
        if sel is None:
            with self.store.connect() as conn:
                sel = build_selector(conn, self.cfg, speaker=scope, state=fp)
            if self.persist:
                from avdb.featurize.mfcc import analysis_basis

                b = analysis_basis()
                arrays = {**sel.to_arrays(), "basis_window": b.window, "basis_mel": b.mel, "basis_dct": b.dct,
                          "basis_hop": np.array(b.hop)}
                save_arrays(self.store.path, key, fp, arrays)
        if self.cfg.guide_window:       # the phone_window guide: fitted once per training split, in the store
            sel.window_fit = self.window_fit(sel)
        self._selectors[scope] = sel
        return sel

    def window_fit(self, sel: Selector):
        """The phone_window model of ``sel``'s training units: from this process's memo, else from
        the store's statistics cache, else fitted (once per training split) and stored."""
        from avdb.select.phone_window import from_arrays, to_arrays
        from avdb.select.trajectory import fit_window_model, window_stat_key
        from avdb.store.summary import read_cached_stat

        stat, state = window_stat_key(self.cfg.window_model, self.cfg.fps), str(sel.units.state)

        def load_or_fit():
            with self.store.read() as duck:            # plain DuckDB: the stored model, if any
                stored = read_cached_stat(duck, stat, state)
            if stored is not None:
                return from_arrays(stored)
            if self.progress is not None:
                self.progress(f"fitting the phone_window guide on {len(sel.units)} training units "
                              "(once per training split)", 0, 0)
            model = fit_window_model(sel, self.cfg.window_model)
            from avdb.store import runs_io

            with self.store.begin() as conn:
                runs_io.put_stat(conn, stat, state, to_arrays(model))
            return model

        return self.store.memoised(stat, f"{state}|{len(sel.units)}", load_or_fit)

    def _basis_from(self, arrays) -> None:
        from avdb.featurize.mfcc import AnalysisBasis

        if self._basis is None and "basis_mel" in arrays:
            self._basis = AnalysisBasis(arrays["basis_window"], arrays["basis_mel"], arrays["basis_dct"],
                                        int(arrays["basis_hop"]))

    @property
    def basis(self):
        """The MFCC bases (from the stored selector when there is one: no librosa import)."""
        if self._basis is None:
            from avdb.featurize.mfcc import analysis_basis

            self._basis = analysis_basis()
        return self._basis

    def used_speakers(self, sel: Selector, selections: list[Selection]) -> dict[str, int]:
        """Speaker → number of chosen units, over ``selections``."""
        if not selections:
            return {}
        takes = sel.units.take_id[np.concatenate([s.rows for s in selections])]
        ids, n = np.unique(takes, return_counts=True)
        out: dict[str, int] = {}
        for t, k in zip(ids.tolist(), n.tolist()):
            name = self.take_speaker.get(int(t), "?")
            out[name] = out.get(name, 0) + int(k)
        return dict(sorted(out.items()))

    # -- utterances --------------------------------------------------------------------------------
    def select(self, targets: list[Targets], times: list[np.ndarray], *, scope: str | None = None,
               exclude_takes: list[int | None] | None = None) -> list[Selection]:
        """Units and frames for many utterances, all from the units of ``scope``."""
        return select_batch(self.selector(scope), targets, times, exclude_takes=exclude_takes)

    def file(self, audio: str | Path, labels: str | Path | None = None, *, tier: str = "phones",
             phones=None) -> FileResult:
        """Animate one new recording (any sample rate: it is resampled to 16 kHz)."""
        from avdb.corpus.audio import read_wav

        wav = read_wav(audio)
        if phones is None:
            phones = read_input_labels(labels, wav.duration_s, tier=tier)
        sel = self.selector(self.scope())
        targets, times = self.prepare(wav, phones, labels=labels, tier=tier, selector=sel)
        (result,) = select_batch(sel, [targets], [times])
        return FileResult(times, result, targets, int((result.backoff > 0).sum()), wav.source_rate, sel.units,
                          self.used_speakers(sel, [result]), self.take_names)

    def prepare(self, wav, phones, *, labels=None, tier: str = "phones", selector: Selector | None = None):
        """(targets, output frame times) of a recording and its phone intervals."""
        from avdb.featurize.mfcc import take_mfcc

        names = [normalise_phone(iv.label) for iv in phones]
        sel = selector or self.selector(self.scope())
        check_phones(names, sel, labels=labels, tier=tier)
        mt, mc = take_mfcc(wav.samples, basis=self.basis)
        targets = make_targets(names, [iv.start_s for iv in phones], [iv.end_s for iv in phones], mt, mc)
        n = int(np.floor(wav.duration_s * self.cfg.fps)) + 1
        return targets, np.arange(n) / self.cfg.fps

    def split(self, split: str, *, run: str | None = None, kind: str = "user",
              log: dict | None = None) -> SplitResult:
        """Synthesize every take of ``split`` from training units; store it as run ``run``.

        Each take is rendered on its own recorded frame times (so evaluation never resamples), from
        its own speaker's units by default (see ``speaker``).
        kind : 'user' (default), or 'sweep' / 'ablation' / 'tune' (never picked as the default run);
        log : extra entries for the run's log (e.g. the swept key and value)."""
        if split not in ("validation", "test", "train"):
            raise AvdbError(f"--split {split!r}: use validation or test")
        run = run or f"{self.cfg.method}"
        t0 = time.perf_counter()
        if not self.speakers:
            raise StoreError(NO_UNITS)
        with self.store.connect() as conn:
            items = split_items(conn, split)
        results: list[Selection | None] = [None] * len(items)
        used: dict[str, int] = {}
        groups: dict[str | None, list[int]] = {}
        for k, it in enumerate(items):
            groups.setdefault(self.scope(it.speaker), []).append(k)
        for scope, ks in groups.items():
            sel = self.selector(scope)
            res = select_batch(sel, [items[k].targets for k in ks], [items[k].times for k in ks],
                               exclude_takes=[items[k].take_id for k in ks] if split == "train" else None)
            for k, r in zip(ks, res):
                results[k] = r
            for name, n in self.used_speakers(sel, res).items():
                used[name] = used.get(name, 0) + n
        speech = float(sum(it.targets.end_s[-1] - it.targets.start_s[0] for it in items))
        n_backoff = int(sum((r.backoff > 0).sum() for r in results))
        from avdb.store import runs_io

        with self.store.begin() as conn:
            run_id = _run_for(conn, run, split, self.cfg, kind=kind, log=log)
            runs_io.save_takes(conn, run_id, [it.take_id for it in items], results, [it.times for it in items],
                               [it.targets for it in items])
            log = _merge_log(conn, run_id, split, {"takes": len(items), "backoff_targets": n_backoff,
                                                    "speech_s": speech, "unit_speakers": used})
            runs_io.set_run_log(conn, run_id, log)
        return SplitResult(run, run_id, len(items), speech, n_backoff, time.perf_counter() - t0, dict(sorted(used.items())))


def synth_split(store: Store, split: str, *, run: str | None = None, cfg: SelectConfig = SelectConfig(),
                speaker: str | None = None, progress=None, kind: str = "user", log: dict | None = None) -> SplitResult:
    """:meth:`Synthesizer.split` with a synthesizer of its own."""
    return Synthesizer(store, cfg, speaker=speaker, progress=progress).split(split, run=run, kind=kind, log=log)


def synth_file(store: Store, audio: str | Path, labels: str | Path | None, *, cfg: SelectConfig = SelectConfig(),
               tier: str = "phones", phones=None, speaker: str | None = None, progress=None) -> FileResult:
    """:meth:`Synthesizer.file` with a synthesizer of its own."""
    return Synthesizer(store, cfg, speaker=speaker, progress=progress).file(audio, labels, tier=tier, phones=phones)


def _run_for(conn, run: str, split: str, cfg: SelectConfig, *, kind: str = "user", log: dict | None = None) -> int:
    """Reuse run ``run`` when it has the same config and kind (adding this split), else start it anew."""
    from avdb.store import runs_io

    return runs_io.reuse_or_create_run(conn, run, split, json.dumps(to_dict(cfg), sort_keys=True), kind=kind,
                                       log=log)


def _merge_log(conn, run_id: int, split: str, entry: dict) -> dict:
    import sqlalchemy as sa

    row = conn.execute(sa.text("SELECT log_json FROM synth_runs WHERE id = :r"), {"r": run_id}).first()
    log = json.loads(row[0] or "{}")
    log.setdefault("splits", {})[split] = entry
    return log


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


MAX_UNKNOWN_SHARE = 0.5   # labels with more unknown symbols than this are not phones of the corpus


def check_phones(names: list[str], sel: Selector, *, labels=None, tier: str = "phones") -> None:
    """Refuse labels that plainly are not phones of the corpus (e.g. a word tier given as ``--tier``):
    more than half of the intervals (silences aside) carry a label no training unit has."""
    speech = [n for n in names if n != "sil"]
    if not speech:
        return
    codes = set(sel.phones_present.tolist())
    present = {k for k, v in sel.vocab.items() if v in codes}
    unknown = [n for n in speech if n not in present]
    if len(unknown) > MAX_UNKNOWN_SHARE * len(speech):
        sample = ", ".join(sorted(set(unknown))[:6])
        raise InputError(labels or "labels", f"{len(unknown)} of {len(speech)} labels are not phones of the "
                         f"corpus ({sample}…)", where=f"tier {tier!r}",
                         fix="pass the phone tier with --tier (see the tiers the file holds)")
