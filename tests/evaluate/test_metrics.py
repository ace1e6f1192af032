"""CC (Eq. 5) and RMSE against hand-computed values; NaN handling; baselines vs the mean."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.evaluate.metrics import cc, rmse, take_mean_cc


def test_cc_and_rmse_by_hand():
    rec = np.array([[1.0], [2.0], [3.0], [4.0]])
    syn = np.array([[2.0], [4.0], [5.0], [9.0]])
    # means 2.5 and 5, deviations (-1.5,-.5,.5,1.5)·(-3,-1,0,4) = 4.5+0.5+0+6 = 11; /4 = 2.75
    # σ_rec = sqrt(1.25), σ_syn = sqrt((9+1+0+16)/4) = sqrt(6.5)
    assert cc(syn, rec)[0] == pytest.approx(2.75 / np.sqrt(1.25 * 6.5))
    assert rmse(syn, rec)[0] == pytest.approx(np.sqrt((1 + 4 + 4 + 25) / 4))


def test_nan_frames_and_columns_are_skipped():
    rec = np.array([[1.0, np.nan], [2.0, np.nan], [3.0, np.nan], [np.nan, np.nan]])
    syn = np.array([[1.0, 5.0], [2.0, 6.0], [3.0, 7.0], [100.0, 8.0]])
    assert cc(syn, rec)[0] == pytest.approx(1.0)
    assert np.isnan(cc(syn, rec)[1]) and np.isnan(rmse(syn, rec)[1])
    assert rmse(syn, rec)[0] == pytest.approx(0.0)


def test_take_mean_differs_from_pooled():
    rec = np.array([[0.0], [1.0], [10.0], [11.0]])
    syn = np.array([[1.0], [0.0], [10.0], [11.0]])
    take = np.array([1, 1, 2, 2])
    assert take_mean_cc(syn, rec, take)[0] == pytest.approx(0.0)   # (-1 + 1) / 2
    assert cc(syn, rec)[0] > 0.9


def test_evaluation_json_shape_and_baselines_beat_the_mean(built_store):
    _, res = built_store
    for split in ("validation", "test"):
        d = res["splits"][split]
        assert set(d) >= {"takes", "frames", "cc", "cc_mean", "cc_take_mean", "rmse"}
        assert d["frames"] > 0 and np.isfinite(d["cc_mean"])
        assert set(d["cc"]) == {"3", "14", "15", "16", "17", "51", "52", "53", "54", "55", "56", "57", "58", "59", "60"}
        mean_rmse = res["baselines"]["train_mean"][split]["rmse_mean"]
        for name in ("phone_mean", "frame_knn", "ridge_context"):
            assert res["baselines"][name][split]["rmse_mean"] < mean_rmse, (name, split)


def test_evaluations_are_stored(built_store):
    store, res = built_store
    with store.connect() as conn:
        rows = conn.exec_driver_sql("SELECT method, split, count(*) FROM evaluations GROUP BY 1, 2").fetchall()
        mean = conn.exec_driver_sql("SELECT cc FROM evaluations WHERE method = 'run' AND split = 'test' "
                                    "AND fap = 'mean'").scalar()
    assert {(m, s) for m, s, _ in rows} >= {("run", "validation"), ("phone_mean", "test")}
    assert all(n == 16 for _, _, n in rows)
    assert mean == pytest.approx(res["splits"]["test"]["cc_mean"], abs=1e-4)


def test_a_constant_stream_has_no_correlation():
    """A constant prediction (the training mean) has no CC, even when its float std is not exactly 0."""
    rec = np.random.default_rng(0).normal(size=(500, 2))
    const = np.full((500, 2), 0.1 + 0.2)           # 0.30000000000000004: std of repeats can be ~1e-17
    const[::3] = 0.3
    assert np.isnan(cc(const, rec)).all()
