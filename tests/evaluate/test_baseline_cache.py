"""The phone_window baseline is fitted once per training split and kept in the store, so a later
``avdb evaluate`` (a new process) reads it instead of refitting — with the same scores."""

from __future__ import annotations

import pytest


def test_a_later_evaluate_reads_the_stored_phone_window_model(built_store, monkeypatch):
    from avdb.evaluate import run

    store, first = built_store            # evaluated once: the fitted model is in stats_cache
    store._memo.clear()                   # as in a new process (nothing memoised)
    monkeypatch.setattr(run, "_fit_window_baseline", lambda *a, **k: pytest.fail("phone_window refitted"))
    again = run.evaluate_run(store, "paper")
    assert again["baselines"]["phone_window"] == first["baselines"]["phone_window"]
    assert again["baseline_models"] == first["baseline_models"]


def test_a_stored_model_of_another_training_split_is_refitted(built_store, built_copy, monkeypatch):
    from avdb.evaluate import run

    store, first = built_copy, built_store[1]
    with store.begin() as conn:           # as if the training split had changed since the fit
        conn.exec_driver_sql("UPDATE stats_cache SET state = 'stale' WHERE key LIKE 'phone_window_baseline:%'")
    store._memo.clear()
    fits = []
    real = run._fit_window_baseline
    monkeypatch.setattr(run, "_fit_window_baseline", lambda *a, **k: fits.append(1) or real(*a, **k))
    again = run.evaluate_run(store, "paper")
    assert fits == [1]
    assert again["baselines"]["phone_window"] == first["baselines"]["phone_window"]


def test_the_guide_reuses_the_baselines_mlp_fit(built_store, tmp_path, monkeypatch):
    """The phone_window guide and the evaluation's phone_window MLP are one fit (the same units,
    context, fps and seed): after an evaluation the guide reads it, bit for bit."""
    import numpy as np

    from avdb.config import replace
    from avdb.select import phone_window
    from avdb.select.methods import AVDB
    from avdb.synthesis.synthesizer import Synthesizer
    from tests.evaluate.test_tune import copy_store

    store = copy_store(built_store[0], tmp_path / "s.duckdb")   # evaluated (baselines fitted) once
    try:
        monkeypatch.setattr(phone_window, "fit_phone_window", lambda *a, **k: pytest.fail("the guide refitted"))
        syn = Synthesizer(store, replace(AVDB, guide_window=1.0, window_min_units=0), writes=True)   # small corpus
        model = syn.selector().window_fit
        monkeypatch.undo()
        from avdb.select.trajectory import fit_window_model

        fresh = fit_window_model(syn.selector(), "mlp")
        for a, b in zip(model.layers, fresh.layers):
            np.testing.assert_array_equal(a, b)
    finally:
        store.close()
