"""``avdb evaluate``'s modes, one entry point: a run beside the baselines (default), a sweep of
one setting, the ablation of the avdb method's levers, or the labels (the aligner's, or the
store's own against reference TextGrids). Returns the JSON object and its text form."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from avdb.errors import AvdbError
from avdb.store.db import Store


def evaluate(store: Store, *, run: str | None = None, sweep: str | None = None, method: str | None = None,
             ablation: bool = False, labels: bool = False, split: str | None = None,
             reference: Path | None = None, session: str | None = None,
             progress=None) -> tuple[dict, Callable[[], str]]:
    """(result, text) of the mode the options ask for (DESIGN.md §6–§7, §12)."""
    from avdb import show

    if sum(map(bool, (sweep, ablation, labels))) > 1:
        raise AvdbError("give one of --sweep, --ablation and --labels")
    if (reference is not None or session is not None) and not labels:
        raise AvdbError("--reference and --session go with --labels")
    if method is not None and labels and reference is not None:
        raise AvdbError(f"--method {method}: --labels --reference scores the store's own labels, which no "
                        "method made — leave --method out")
    if method is not None and not (sweep or labels):   # (it was ignored)
        raise AvdbError(f"--method {method}: goes with --sweep or --labels — a run is scored with --run NAME "
                        f"(e.g. --run {method})")
    from avdb.config import SPLITS

    if split is not None and split not in SPLITS:          # (reported as "in split nonsense")
        raise AvdbError(f"--split {split!r}: use one of {', '.join(SPLITS)}")
    if method not in (None, "avdb", "paper"):
        raise AvdbError(f"--method {method!r}: use avdb or paper")
    method = method or "avdb"
    if labels and reference is not None:
        from avdb.evaluate.labels import evaluate_reference

        res = evaluate_reference(store, reference, split=split, session=session)
        return res, lambda: show.reference_labels(res, reference)
    if labels:
        from avdb.evaluate.labels import evaluate_labels

        res = evaluate_labels(store, split=split or "test", method=method)
        return res, lambda: show.labels(res)
    if ablation:
        from avdb.evaluate.sweep import run_ablation

        res = run_ablation(store)
        return res, lambda: show.ablation(res)
    if sweep:
        from avdb.evaluate.sweep import parse_sweep, run_sweep

        res = run_sweep(store, *parse_sweep(sweep), method=method)
        return res, lambda: show.sweep(res)
    from avdb.evaluate.run import evaluate_run
    from avdb.evaluate.tables import cc_table

    res = evaluate_run(store, run, progress=progress)
    return {k: v for k, v in res.items() if k != "config"}, lambda: cc_table(res)
