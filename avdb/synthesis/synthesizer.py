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

from avdb.config import SelectConfig, to_json
from avdb.errors import AvdbError, StoreError
from avdb.select.lockstep import NO_UNITS, build_selector, select_batch
from avdb.select.selector import Selection, Selector, Targets
from avdb.synthesis.labels import check_phones, read_input_labels
from avdb.synthesis.targets import make_targets, prepare_targets

if TYPE_CHECKING:                     # SQLAlchemy loads only where a command writes (not one-file synth)
    from avdb.featurize.mfcc import AnalysisBasis
    from avdb.store.db import Store
    from avdb.store.units_io import UnitTable

CACHE_VERSION = 3  # bump when the selector's stored arrays change meaning


def unit_scope(speaker: str | None, own: str | None, speakers: dict[str, int]) -> str | None:
    """The speaker rule: whose units an utterance of speaker ``own`` is built from (a name, or None
    for everyone's). ``speaker`` is the user's choice: None (a take's own speaker when that speaker
    has training units and the store has several, else everyone), ``"all"``, or a name."""
    if speaker == "all":
        return None
    if speaker is not None:
        return speaker
    return own if own in speakers and len(speakers) > 1 else None


def count_speakers(take_ids: np.ndarray, take_speaker: dict[int, str]) -> dict[str, int]:
    """Speaker → number of chosen units, from the chosen units' source takes."""
    ids, n = np.unique(np.asarray(take_ids, dtype=np.int64), return_counts=True)
    out: dict[str, int] = {}
    for t, k in zip(ids.tolist(), n.tolist()):
        name = take_speaker.get(int(t), "?")
        out[name] = out.get(name, 0) + int(k)
    return dict(sorted(out.items()))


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
    units: UnitTable
    unit_speakers: dict[str, int]     # speaker → chosen units
    take_names: dict[int, str] | None = None   # training take id → name
    notes: tuple[str, ...] = ()                # e.g. a damaged cache file discarded and rebuilt


def split_items(conn, split: str) -> list[SplitItem]:
    """Every take of ``split`` with its targets and recorded frame times."""
    from avdb.store.frames_io import fap_times_by_take, mfcc_by_take, phones_by_take, split_takes

    takes = split_takes(conn, split)
    if not len(takes["id"]):
        raise StoreError(f"no takes in split {split!r} — run `avdb split` first")
    phones = phones_by_take(conn, "t.split = ?", (split,))
    mfcc = mfcc_by_take(conn, "t.split = ?", (split,))
    fr = fap_times_by_take(conn, split)
    ends: np.ndarray = np.r_[takes["id"], np.inf]
    bounds = np.searchsorted(fr["take_id"], ends)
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


def unit_bank_key(cfg: SelectConfig, speaker: str | None) -> str:
    """Where the detrended bank of lever ``unit_detrend`` is kept (:meth:`Selector.unit_bank_arrays`):
    it depends on the selector's units and the detrend's window and share."""
    return "unit-bank:" + json.dumps([CACHE_VERSION, cache_key(cfg, speaker), float(cfg.unit_detrend),
                                      float(cfg.detrend_share)])


class Synthesizer:
    """The warm selector(s) of one store and configuration — build once per command.

    speaker : ``None`` — split synthesis uses each take's own speaker's units when that speaker has
    training units (else everyone's), file synthesis everyone's; ``"all"`` — everyone's; a name —
    that speaker's only.
    persist : save a selector built here in the store's selector cache (a later process loads it).
    writes : this command may write derived statistics into the store (a split synthesis, tune);
    otherwise they are kept in the cache folder and the store file is left as it was.
    """

    def __init__(self, store: Store, cfg: SelectConfig = SelectConfig(), *, speaker: str | None = None,
                 persist: bool = True, progress=None, writes: bool = False):
        self.store, self.cfg, self.speaker, self.persist, self.writes = store, cfg, speaker, persist, writes
        self.progress = progress       # told of the one-time phone_window fit (avdb/progress.py)
        self._selectors: dict[str | None, Selector] = {}
        self._basis: AnalysisBasis | None = None
        self.notes: list[str] = []     # one line each: a cache file discarded and rebuilt, …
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
        """The units an utterance of speaker ``own`` is built from (:func:`unit_scope`)."""
        return unit_scope(self.speaker, own, self.speakers)

    def selector(self, scope: str | None = None) -> Selector:
        """The selector of ``scope`` (None: every speaker), loaded from the cache or built (and saved)."""
        if scope in self._selectors:
            return self._selectors[scope]
        from avdb.store.cache_io import load_arrays, load_with, save_arrays
        from avdb.store.units_io import content_fingerprint

        key = cache_key(self.cfg, scope)
        with self.store.read() as duck:
            fp = content_fingerprint(duck, speaker=scope)

        bank_key = unit_bank_key(self.cfg, scope) if self.cfg.unit_detrend else None

        def use(arrays):
            kept = None if bank_key is None else load_arrays(self.store.path, bank_key, fp, notes=self.notes)
            sel = Selector.from_arrays(arrays, self.cfg, state=fp, unit_bank=kept)
            self._basis_from(arrays)
            return sel

        # a damaged, foreign or non-regular cache file is a note and a rebuild, never an error
        sel = load_with(self.store.path, key, fp, use, notes=self.notes)
        if sel is None:
            with self.store.connect() as conn:
                sel = build_selector(conn, self.cfg, speaker=scope, state=fp)
            if self.persist:
                from avdb.featurize.mfcc import analysis_basis

                b = analysis_basis()
                arrays = {**sel.to_arrays(), "basis_window": b.window, "basis_mel": b.mel, "basis_dct": b.dct,
                          "basis_hop": np.array(b.hop)}
                save_arrays(self.store.path, key, fp, arrays, notes=self.notes)
        if bank_key is not None and self.persist and not sel.unit_bank_kept:   # the detrend: once per split
            save_arrays(self.store.path, bank_key, fp, sel.unit_bank_arrays(), notes=self.notes)
        if self.cfg.mfcc_normalise:     # whose voice each unit is: per-speaker cepstral normalisation
            sel.set_unit_speakers(self.take_speaker)
        if self.cfg.guide_window and sel.window_supported:   # the phone_window guide: fitted once per
            sel.window_fit = self.window_fit(sel)              # training split, in the store (none where it falls back)
        self._selectors[scope] = sel
        return sel

    def window_fit(self, sel: Selector):
        """The phone_window model of ``sel``'s training units, fitted once per training split and
        kept by :func:`avdb.synthesis.derived.derived` (in the store when this synthesizer
        ``writes``, else in the cache folder)."""
        from avdb.select.phone_window import from_arrays, to_arrays
        from avdb.select.trajectory import fit_window_model, window_stat_key
        from avdb.synthesis.derived import derived

        def fit():
            if self.progress is not None:
                self.progress(f"fitting the phone_window guide on {len(sel.units)} training units "
                              "(once per training split)", 0, 0)
            return fit_window_model(sel, self.cfg.window_model)

        return derived(self.store, window_stat_key(self.cfg.window_model, self.cfg.fps), str(sel.units.state), fit,
                       writes=self.writes, to_json=to_arrays, from_json=from_arrays, memo=str(len(sel.units)),
                       notes=self.notes)

    def _basis_from(self, arrays) -> None:
        from avdb.featurize.mfcc import AnalysisBasis

        if self._basis is None and "basis_mel" in arrays:
            self._basis = AnalysisBasis(arrays["basis_window"], arrays["basis_mel"], arrays["basis_dct"],
                                        int(arrays["basis_hop"]))

    @property
    def basis(self) -> AnalysisBasis:
        """The MFCC bases (from the stored selector when there is one: no librosa import)."""
        if self._basis is None:
            from avdb.featurize.mfcc import analysis_basis

            self._basis = analysis_basis()
        return self._basis

    def used_speakers(self, sel: Selector, selections: list[Selection]) -> dict[str, int]:
        """Speaker → number of chosen units, over ``selections``."""
        if not selections:
            return {}
        return count_speakers(sel.units.take_id[np.concatenate([s.rows for s in selections])], self.take_speaker)

    # -- utterances --------------------------------------------------------------------------------
    def select(self, targets: list[Targets], times: list[np.ndarray], *, scope: str | None = None,
               exclude_takes: list[int | None] | None = None) -> list[Selection]:
        """Units and frames for many utterances, all from the units of ``scope``."""
        return select_batch(self.selector(scope), targets, times, exclude_takes=exclude_takes)

    def file(self, audio: str | Path, labels: str | Path | None = None, *, tier: str = "phones",
             phones=None) -> FileResult:
        """Animate one new recording (any sample rate: it is resampled to 16 kHz) from its phone
        intervals ``phones``, or from the TextGrid ``labels``."""
        from avdb.corpus.audio import read_wav

        wav = read_wav(audio)
        if phones is None:
            if labels is None:
                raise AvdbError(f"{audio}: no labels — give --labels TEXTGRID, or --text / nothing to align")
            phones = read_input_labels(labels, wav.duration_s, tier=tier)
        sel = self.selector(self.scope())
        targets, times = self.prepare(wav, phones, labels=labels, tier=tier, selector=sel)
        (result,) = select_batch(sel, [targets], [times])
        return FileResult(times, result, targets, int((result.backoff > 0).sum()), wav.source_rate, sel.units,
                          self.used_speakers(sel, [result]), self.take_names, tuple(self.notes))

    def prepare(self, wav, phones, *, labels=None, tier: str = "phones", selector: Selector | None = None):
        """(targets, output frame times) of a recording and its phone intervals, checked against
        the phones of the corpus."""
        sel = selector or self.selector(self.scope())
        return prepare_checked(wav, phones, sel, basis=self.basis, fps=self.cfg.fps, labels=labels, tier=tier)

    def split(self, split: str, *, run: str | None = None, kind: str = "user",
              log: dict | None = None, items: list[SplitItem] | None = None, memo=None) -> SplitResult:
        """Synthesize every take of ``split`` from training units; store it as run ``run``.

        Each take is rendered on its own recorded frame times (so evaluation never resamples), from
        its own speaker's units by default (see ``speaker``).
        kind : 'user' (default), or 'sweep' / 'ablation' / 'tune' (never picked as the default run);
        log : extra entries for the run's log (e.g. the swept key and value);
        items, memo : the split's takes already read, and a :class:`avdb.synthesis.search.SearchMemo`
        shared by configurations of one search (:class:`avdb.synthesis.search.SplitSearch`)."""
        if split not in ("validation", "test", "train"):
            raise AvdbError(f"--split {split!r}: use validation or test")
        run = run or f"{self.cfg.method}"
        t0 = time.perf_counter()
        if not self.speakers:
            raise StoreError(NO_UNITS)
        if items is None:
            with self.store.connect() as conn:
                items = split_items(conn, split)
        results, used = self.split_selections(split, items, memo=memo)
        speech = float(sum(it.targets.end_s[-1] - it.targets.start_s[0] for it in items))
        n_backoff = int(sum((r.backoff > 0).sum() for r in results))
        from avdb.store import runs_io

        with self.store.begin() as conn:
            run_id = _run_for(conn, run, split, self.cfg, kind=kind, log=log)
            runs_io.save_takes(conn, run_id, [it.take_id for it in items], results, [it.times for it in items],
                               [it.targets for it in items])
            from avdb.store.summary import labelling

            # the takes' own stored labels: per session, a TextGrid's or the self-labelling aligner's
            log = runs_io.merge_split_log(conn, run_id, split, {"takes": len(items), "backoff_targets": n_backoff,
                                                    "speech_s": speech, "unit_speakers": used,
                                                    "labelling": {"front_end": "store", "sessions": labelling(conn)}})
            runs_io.set_run_log(conn, run_id, log)
        return SplitResult(run, run_id, len(items), speech, n_backoff, time.perf_counter() - t0, dict(sorted(used.items())))

    def split_selections(self, split: str, items: list[SplitItem], *, memo=None
                         ) -> tuple[list[Selection], dict[str, int]]:
        """The selection of every item (in order), each from its scope's units, and speaker → chosen
        units. ``memo`` (a :class:`avdb.synthesis.search.SearchMemo`) shares each chunk's stacked
        targets, candidates and search between configurations: the same numbers as without it."""
        found: list[Selection | None] = [None] * len(items)
        used: dict[str, int] = {}
        groups: dict[str | None, list[int]] = {}
        for k, it in enumerate(items):
            groups.setdefault(self.scope(it.speaker), []).append(k)
        for scope, ks in groups.items():
            sel = self.selector(scope)
            targets, times = [items[k].targets for k in ks], [items[k].times for k in ks]
            exclude: list[int | None] | None = [items[k].take_id for k in ks] if split == "train" else None
            if memo is None:
                res = select_batch(sel, targets, times, exclude_takes=exclude)
            else:
                res = memo.select(sel, (split, scope), targets, times, exclude_takes=exclude)
            for k, r in zip(ks, res):
                found[k] = r
            for name, n in self.used_speakers(sel, res).items():
                used[name] = used.get(name, 0) + n
        results = [r for r in found if r is not None]
        assert len(results) == len(items)      # every item is in one scope's group
        return results, used


def synth_split(store: Store, split: str, *, run: str | None = None, cfg: SelectConfig = SelectConfig(),
                speaker: str | None = None, progress=None, kind: str = "user", log: dict | None = None) -> SplitResult:
    """:meth:`Synthesizer.split` with a synthesizer of its own."""
    return Synthesizer(store, cfg, speaker=speaker, progress=progress, writes=True).split(split, run=run, kind=kind,
                                                                                          log=log)


def synth_file(store: Store, audio: str | Path, labels: str | Path | None, *, cfg: SelectConfig = SelectConfig(),
               tier: str = "phones", phones=None, speaker: str | None = None, progress=None) -> FileResult:
    """:meth:`Synthesizer.file` with a synthesizer of its own."""
    return Synthesizer(store, cfg, speaker=speaker, progress=progress).file(audio, labels, tier=tier, phones=phones)


def _run_for(conn, run: str, split: str, cfg: SelectConfig, *, kind: str = "user", log: dict | None = None) -> int:
    """Reuse run ``run`` when it has the same config and kind (adding this split), else start it anew."""
    from avdb.store import runs_io

    return runs_io.reuse_or_create_run(conn, run, split, to_json(cfg), kind=kind, log=log)


def prepare_checked(wav, phones, sel: Selector, *, basis, fps: float, labels=None, tier: str = "phones"):
    """:func:`avdb.synthesis.targets.prepare_targets` after refusing labels that are not phones of
    the corpus of ``sel`` (:func:`avdb.synthesis.labels.check_phones`)."""
    from avdb.corpus.phones import avdb_phone

    check_phones([avdb_phone(iv.label, spoken_noise="spn") for iv in phones], sel.phone_names, labels=labels, tier=tier)
    return prepare_targets(wav, phones, basis=basis, fps=fps)
