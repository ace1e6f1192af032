"""The marker low-pass (featurize/lowpass.py): it removes measurement noise, adds no delay, keeps
gaps, and on the demo talker brings the recorded FAPs closer to the generator's truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from avdb.featurize.lowpass import lowpass

RATE = 75.0


def _lip_track(n: int, rng) -> np.ndarray:
    t = np.arange(n) / RATE
    return 20 * np.sin(2 * np.pi * 2.0 * t)[:, None] + 10 * np.sin(2 * np.pi * 4.5 * t[:, None] + rng.uniform(0, 6, 3))


def test_white_noise_is_removed_and_speech_motion_kept():
    rng = np.random.default_rng(0)
    clean = _lip_track(600, rng)
    noisy = clean + rng.normal(0, 5.0, clean.shape)
    out = lowpass(noisy, RATE, cutoff_hz=12.0)
    assert np.sqrt(np.mean((out - clean) ** 2)) < 0.6 * 5.0       # most of the noise power is above 12 Hz
    assert np.sqrt(np.mean((lowpass(clean, RATE) - clean) ** 2)) < 0.25  # 2–4.5 Hz motion passes (1 % of its size)


def test_zero_phase_adds_no_delay():
    rng = np.random.default_rng(1)
    clean = _lip_track(600, rng)[:, 0]
    out = lowpass(clean + rng.normal(0, 3.0, clean.shape), RATE)
    lags = range(-5, 6)
    best = max(lags, key=lambda k: np.corrcoef(np.roll(out, k)[10:-10], clean[10:-10])[0, 1])
    assert best == 0


def test_gaps_stay_gaps_and_each_finite_run_is_filtered():
    rng = np.random.default_rng(2)
    x = _lip_track(300, rng) + rng.normal(0, 5.0, (300, 3))
    x[100:110, 1] = np.nan
    out = lowpass(x, RATE)
    assert np.isnan(out[100:110, 1]).all() and np.isfinite(np.delete(out, range(100, 110), 0)).all()
    assert not np.allclose(out[:100, 1], x[:100, 1]) and not np.allclose(out[110:, 1], x[110:, 1])
    short = np.full((300, 1), np.nan)
    short[50:55, 0] = [1.0, 5.0, 2.0, 7.0, 3.0]                    # too short to filter: kept as it is
    assert np.array_equal(lowpass(short, RATE), short, equal_nan=True)


@pytest.mark.parametrize("cutoff, rate", [(0.0, RATE), (12.0, 25.0)])
def test_off_or_too_slow_a_capture_leaves_the_markers_alone(cutoff, rate):
    x = np.random.default_rng(3).normal(size=(200, 4, 3))
    assert np.array_equal(lowpass(x, rate, cutoff_hz=cutoff), x)


def test_demo_faps_come_closer_to_the_truth(tmp_path):
    """With the default 0.2 mm marker noise, the filtered FAPs are nearer the generator's truth
    on every FAP (RMSE at most 60 % of the unfiltered)."""
    from avdb.corpus.demo import DemoConfig, generate_corpus
    from avdb.corpus.demo.generate import read_truth
    from avdb.corpus.session import load_session
    from avdb.featurize.session import featurize_session

    folder = generate_corpus(tmp_path / "noisy", DemoConfig(sentences=2, reps=2, test_sentences=1, seed=5))
    data = load_session(folder)
    raw = dataclasses.replace(data, spec=dataclasses.replace(data.spec, lowpass_hz=0.0))
    err = {}
    for name, d in (("raw", raw), ("filtered", data)):
        rows = []
        for take, tf in zip(d.takes, featurize_session(d).takes):
            _, truth = read_truth(folder / f"{take.name}.faps.csv")
            rows.append(tf.fap - truth)
        err[name] = np.sqrt(np.nanmean(np.vstack(rows) ** 2, axis=0))
    assert (err["filtered"] < 0.6 * err["raw"]).all(), (err["filtered"], err["raw"])


def test_session_toml_lowpass_must_be_a_frequency(tmp_path):
    from avdb.corpus.session import read_spec
    from avdb.errors import InputError

    (tmp_path / "session.toml").write_text('speaker = "a"\nlowpass_hz = "fast"\n[markers]\n"8.1" = "L"\n')
    with pytest.raises(InputError) as e:
        read_spec(tmp_path)
    assert "lowpass_hz" in str(e.value) and "session.toml" in str(e.value)
    (tmp_path / "session.toml").write_text('speaker = "a"\nlowpass_hz = 0\n[markers]\n"8.1" = "L"\n')
    assert read_spec(tmp_path).lowpass_hz == 0.0


def test_the_lowpass_is_a_featurize_setting_not_part_of_an_adapter_sessions_content(tmp_path):
    """Stores imported before ``lowpass_hz`` existed keep their content hash (so ``avdb featurize``
    and a re-import still recognise the same files)."""
    from avdb.corpus.adapters.common import make_session
    from avdb.corpus.session import SessionSpec

    spec = SessionSpec(folder=tmp_path, name="hprc-M01", speaker="M01", format="hprc")
    take = type("T", (), {"content_hash": "abc"})()
    a = make_session(spec, [take], [])
    b = make_session(dataclasses.replace(spec, lowpass_hz=0.0), [take], [])
    assert a.content_hash == b.content_hash


def test_featurize_records_the_lowpass_it_used(tmp_path):
    import json

    from avdb.corpus.demo import DemoConfig, generate_corpus
    from avdb.importer import import_path, refresh_features
    from avdb.store import init_store, open_store
    from tests.cli_runner import run_avdb

    folder = generate_corpus(tmp_path / "c", DemoConfig(sentences=1, reps=2, test_sentences=1, seed=2))
    store = init_store(tmp_path / "s.duckdb")
    import_path(store, folder)
    with store.connect() as conn:
        conn.exec_driver_sql("UPDATE sessions SET config_json = '{}'")   # as a store of an older avdb
        conn.commit()
    store.close()
    info = run_avdb("info", "--db", str(tmp_path / "s.duckdb"))
    assert "markers unfiltered (stored before avdb low-passed them: `avdb featurize` does)" in info.stdout
    store = open_store(tmp_path / "s.duckdb")
    assert refresh_features(store) == ["featurized session 'demo': 4 takes"]
    with store.read() as duck:
        cfg = json.loads(duck.execute("SELECT config_json FROM sessions").fetchone()[0])
    assert cfg["lowpass_hz"] == 12.0 and cfg["name"] == "demo"
    store.close()
    assert "75 Hz, markers low-passed at 12 Hz" in run_avdb("info", "--db", str(tmp_path / "s.duckdb")).stdout
