"""A process that evaluates several runs of one store (``avdb demo``) fits and scores the baselines
once: every later run gets exactly the baseline scores a fresh evaluation gives."""

from __future__ import annotations

import pytest

from tests.evaluate.test_tune import copy_store


def test_a_second_run_reuses_the_baselines_and_scores_them_the_same(built_store, tmp_path, monkeypatch):
    from avdb.evaluate import run
    from avdb.select.methods import method_config
    from avdb.synthesis.synthesizer import synth_split

    store = copy_store(built_store[0], tmp_path / "m.duckdb")
    try:
        first = run.evaluate_run(store, "paper")
        synth_split(store, "validation", run="other", cfg=method_config("avdb"))
        monkeypatch.setattr(run, "Baselines", lambda *a, **k: pytest.fail("baselines refitted"))
        other = run.evaluate_run(store, "other")
        assert other["baselines"] == {k: {"validation": v["validation"]} for k, v in first["baselines"].items()}
        assert other["splits"]["validation"] != first["splits"]["validation"]     # the run itself is scored
        monkeypatch.undo()
        store._memo.clear()                 # as a new process: fitted and scored again, the same numbers
        assert run.evaluate_run(store, "paper")["baselines"] == first["baselines"]
        with store.begin() as conn:         # another training split: fitted again
            conn.exec_driver_sql("UPDATE takes SET split = 'none' WHERE id = (SELECT min(id) FROM takes "
                                 "WHERE split = 'train')")
        fits = []
        real = run.Baselines
        monkeypatch.setattr(run, "Baselines", lambda *a, **k: fits.append(1) or real(*a, **k))
        run.evaluate_run(store, "paper")
        assert fits == [1]
    finally:
        store.close()
