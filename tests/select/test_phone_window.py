"""The phone_window regressor (Taylor et al. 2017) on constructed data and as a baseline."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from avdb.select.phone_window import fit_phone_window, predict_phone_window, window_design

FPS = 75.0
TARGET = {"a": 10.0, "b": -20.0, "c": 5.0, "sil": 0.0}


def utterances(seed: int, n: int = 20):
    """Segments of phones on one axis (utterances 100 s apart); FAP 0 is the phone's target
    smoothed over ±3 frames (coarticulation), FAP 1 is its mirror, the rest not captured."""
    rng = np.random.default_rng(seed)
    ph, st, en, times = [], [], [], []
    for u in range(n):
        t = 100.0 * u
        for p in ["sil", *rng.choice(["a", "b", "c"], size=8), "sil"]:
            d = rng.uniform(0.06, 0.16)
            ph.append(str(p))
            st.append(t)
            en.append(t + d)
            t += d
        times.append(np.arange(100.0 * u, t, 1 / FPS))
    times = np.concatenate(times)
    st, en = np.array(st), np.array(en)
    j = np.searchsorted(st, times, side="right") - 1
    raw = np.array([TARGET[ph[i]] for i in j])
    y = np.convolve(raw, np.ones(7) / 7, mode="same")
    faps = np.full((len(times), 15), np.nan)
    faps[:, 0], faps[:, 1] = y, -y
    return np.array(ph), np.array(ph), st, en, times, faps


@pytest.mark.parametrize("kind", ["ridge", "mlp"])
def test_learns_a_phone_driven_trajectory(kind):
    train, test = utterances(0), utterances(1, n=5)
    m = fit_phone_window(*train, kind=kind, fps=FPS, max_iter=60)
    pred = predict_phone_window(m, *test[:5])
    truth = test[5]
    err = np.sqrt(np.mean((pred[:, 0] - truth[:, 0]) ** 2))
    assert err < 0.3 * np.std(truth[:, 0])              # far better than the mean
    assert np.isnan(pred[:, 2:]).all()                  # never-captured FAPs stay NaN


def test_window_sees_neighbours_and_edges():
    phones = {"<edge>": 0, "a": 1, "b": 2}
    classes = {"<edge>": 0, "x": 1}
    X = window_design(["a", "b"], ["x", "x"], [0.0, 0.1], [0.1, 0.2], np.array([0.0, 0.15]), phones=phones,
                      classes=classes, context=2, fps=FPS).toarray()
    block = 5
    # frame 0 at t=0: steps −2, −1 fall before the first phone (edge); step 0 reads 'a'
    assert X[0, 0 * block + 0] == 1 and X[0, 1 * block + 0] == 1 and X[0, 2 * block + 1] == 1
    # frame 1 at 0.15 s: step +2 (0.177 s) still in 'b'
    assert X[1, 4 * block + 2] == 1
    assert X.shape[1] == 5 * block + 3


def test_baseline_trains_on_train_only_and_beats_train_mean(built_store, tmp_path):
    """Scrambling every validation and test FAP frame leaves the fitted baseline unchanged, and it
    beats the trivial predictor (train mean) on RMSE."""
    from avdb.config import EvalConfig
    from avdb.evaluate.run import Baselines, evaluate_run, split_frames
    from avdb.store import open_store
    from avdb.store.units_io import load_units
    from tests.evaluate.test_tune import copy_store

    store, _ = built_store
    with store.begin() as conn:
        conn.exec_driver_sql("CHECKPOINT")
    shutil.copy(store.path, tmp_path / "copy.duckdb")
    other = open_store(tmp_path / "copy.duckdb")
    with other.begin() as conn:
        conn.exec_driver_sql("UPDATE fap_frames SET fap3 = fap3 * -7 + 13, fap52 = 99 WHERE take_id IN "
                             "(SELECT id FROM takes WHERE split IN ('validation', 'test'))")
    cfg = EvalConfig(window_model="ridge")
    preds = []
    for s in (store, other):
        with s.connect() as conn:
            base = Baselines(conn, load_units(conn, split="train"), cfg)
            rid = conn.exec_driver_sql("SELECT id FROM synth_runs WHERE name = 'paper'").scalar()
            preds.append(base.predict(conn, "validation", split_frames(conn, rid, "validation"))["phone_window"])
    np.testing.assert_array_equal(preds[0], preds[1])
    other.close()
    mine = copy_store(store, tmp_path / "ridge.duckdb")   # the shared store keeps its MLP scores
    res = evaluate_run(mine, "paper", cfg=EvalConfig(window_model="ridge"))
    mine.close()
    for sp in ("validation", "test"):
        pw, tm = res["baselines"]["phone_window"][sp], res["baselines"]["train_mean"][sp]
        assert pw["rmse_mean"] < tm["rmse_mean"]
        assert "perceptual" in pw and "perceptual" in res["splits"][sp]


def test_model_round_trips_through_arrays():
    from avdb.select.phone_window import from_arrays, to_arrays

    train, test = utterances(2, n=6), utterances(3, n=2)
    for kind in ("ridge", "mlp"):
        m = fit_phone_window(*train, kind=kind, fps=FPS, max_iter=5)
        again = from_arrays(json.loads(json.dumps(to_arrays(m))))
        np.testing.assert_allclose(predict_phone_window(again, *test[:5]), predict_phone_window(m, *test[:5]),
                                   rtol=1e-9, atol=1e-9)


def test_prediction_gathers_exactly_the_design_matrix_rows():
    """Prediction needs no scipy (a cold synth): gathering the one-hot columns equals X @ W."""
    from avdb.select.phone_window import _design_times, window_codes, window_design

    rng = np.random.default_rng(3)
    phones = {"<edge>": 0, "aa": 1, "b": 2, "s": 3}
    classes = {"<edge>": 0, "open": 1, "stop": 2}
    seg = (np.array(["aa", "b", "s", "zz"]), np.array(["open", "stop", "stop", "open"]),
           np.array([0.0, 0.2, 0.35, 0.6]), np.array([0.2, 0.35, 0.6, 0.9]))
    times = np.arange(0, 1.0, 1 / 75)
    kw = {"phones": phones, "classes": classes, "context": 3, "fps": 75.0}
    X = window_design(*seg, times, **kw)
    W = rng.normal(size=(X.shape[1], 5))
    np.testing.assert_allclose(_design_times(*window_codes(*seg, times, **kw), W), X @ W, rtol=1e-12)
