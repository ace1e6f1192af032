"""``avdb demo``: the whole pipeline on the embedded demo talker, in order:
generate → import → split (paper scheme) → synth validation + test with ``paper`` → ``avdb tune``
(validation only) → synth validation + test with the tuned ``avdb`` → evaluate → ablation and
α sweep → report. Each step calls the same library function its CLI command does."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from avdb.errors import AvdbError
from avdb.progress import Progress


class StageClock:
    """Wall time per demo stage (a stage entered twice adds up), for the closing line of the demo
    and ``avdb bench``'s ``demo_stages``."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.cpu: dict[str, float] = {}         # CPU seconds of this process per stage (all threads)
        self._t, self._c = time.perf_counter(), time.process_time()

    def lap(self, stage: str) -> float:
        """Charge the time since the previous lap to ``stage``; returns that (wall) time."""
        now, cpu = time.perf_counter(), time.process_time()
        dt, self._t = now - self._t, now
        self.seconds[stage] = self.seconds.get(stage, 0.0) + dt
        self.cpu[stage] = self.cpu.get(stage, 0.0) + cpu - self._c
        self._c = cpu
        return dt

    def line(self) -> str:
        """One line: every stage's wall / CPU seconds, in the order they ran, and the totals (CPU
        says what the stage costs; wall also what else the machine was doing)."""
        parts = ", ".join(f"{k} {v:.1f}/{self.cpu.get(k, 0.0):.1f}" for k, v in self.seconds.items())
        return (f"stage times (s, wall/CPU): {parts}; total {sum(self.seconds.values()):.1f}/"
                f"{sum(self.cpu.values()):.1f}")


def _after_bar(say: Callable[[str], None], bar) -> Callable[[str], None]:
    def said(message: str) -> None:
        getattr(bar, "close", lambda: None)()
        say(message)
    return said


def run_demo(out: str | Path, *, sentences: int = 40, reps: int = 5, test_sentences: int = 9, seed: int = 0,
             say: Callable[[str], None] | None = print, progress: Progress | None = None) -> dict:
    """Run every step; ``say`` gets one line per step, ``progress`` the long steps' progress."""
    from avdb.corpus.demo import DemoConfig, generate_corpus
    from avdb.evaluate.run import evaluate_run
    from avdb.evaluate.tables import cc_table
    from avdb.evaluate.tune import tune
    from avdb.formats.outpath import check_output_folder
    from avdb.importer import import_path
    from avdb.reports.render import render_report
    from avdb.select.methods import store_config
    from avdb.show import tune_summary
    from avdb.store import init_store
    from avdb.store.corpus_ops import paper_split

    if sentences < 1 or reps < 2:
        raise AvdbError("--sentences must be >= 1 and --reps >= 2 (one repetition is kept for validation)")
    if progress is not None and say is not None:     # a finished bar line before each message
        say = _after_bar(say, progress)
    say = say or (lambda _m: None)
    out = check_output_folder(out, subfolders=("corpus", "report"))     # before any work: one line if not
    t0 = time.perf_counter()
    clock = StageClock()
    folder = generate_corpus(out / "corpus", DemoConfig(sentences=sentences, reps=reps,
                                                         test_sentences=test_sentences, seed=seed),
                             progress=progress)
    say(f"generated the demo talker's corpus in {folder} ({clock.lap('generate'):.1f} s)")
    db = out / "avdb.duckdb"
    store = init_store(db)
    r = import_path(store, folder, replace=True, progress=progress)
    clock.lap("import")
    say(r.message)
    with store.begin() as conn:
        counts = paper_split(conn)
    clock.lap("split")
    say("split (paper scheme): " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    from avdb.synthesis.search import SplitSearch

    search = SplitSearch(store)        # one warm search for the runs, the ablation and the sweep
    results = {}
    for method in ("paper", "avdb"):
        if method == "avdb":      # the store's own levers, chosen on validation only (issue 18)
            tuned = tune(store)
            clock.lap("tune")
            say("tune: " + tune_summary(tuned))
        cfg = store_config(store, method)      # paper: always the paper's
        for split in ("validation", "test"):
            s = search.split(cfg, split, run=method)
            say(f"synth {method} {split}: {s.takes} takes, {s.speech_s:.1f} s of speech in {s.seconds:.2f} s")
        clock.lap("synth")
        results[method] = evaluate_run(store, method)
        clock.lap("evaluate")
    from avdb.evaluate.sweep import run_ablation, run_sweep

    ablation = run_ablation(store, search=search)
    clock.lap("ablation")
    run_sweep(store, "alpha", [0.0, 0.25, 0.5, 0.75, 1.0], method="avdb", search=search)
    clock.lap("sweep")
    say("ablation (validation / test CC): " + ", ".join(
        f"{k} {v['validation']:.3f}/{v['test']:.3f}" for k, v in ablation.items()))
    from avdb.corpus.demo.ceiling import demo_ceiling, describe

    ceiling = demo_ceiling(store, folder)          # the headroom: what phones and audio can predict at all
    say(describe(ceiling))
    index = render_report(store, out / "report", run="avdb")
    clock.lap("report")
    for method in ("paper", "avdb"):
        say("")
        say(cc_table(results[method]))
    say("")
    say(f"report: {index}  (open it in a browser; the player is on each take page)")
    say(f"store: {db}   total {time.perf_counter() - t0:.1f} s")
    say(clock.line())
    return {"stages": dict(clock.seconds), "stages_cpu": dict(clock.cpu), "report": str(index), "store": str(db),
            "ablation": ablation, "ceiling": ceiling,
            "runs": {m: {sp: v["cc_mean"] for sp, v in r["splits"].items()} for m, r in results.items()},
            "baselines": {b: {sp: v["cc_mean"] for sp, v in d.items()}
                          for b, d in results["avdb"]["baselines"].items()}}
