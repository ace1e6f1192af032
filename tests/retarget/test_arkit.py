"""ARKit weights: the Live Link Face layout of the real capture, Live Link timecodes, 0…1
weights, JawOpen following FAP 3 and ARKit's lips-together semantics on demo takes."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest

from avdb.config import FAP_COLUMNS, FAP_IDS
from avdb.retarget.arkit import ARKIT_NAMES, arkit_weights, mapping_table
from avdb.retarget.calibration import KEY, arkit_calibration

# ../shared beside the repository (a worktree sits one level deeper: the nearest ancestor holding it)
SHARED = next((p / "shared" for p in Path(__file__).resolve().parents if (p / "shared" / "data").is_dir()),
              Path("shared"))
LIVELINK = SHARED / "data" / "formats" / "livelinkface" / "alex_rom_3_first60.csv"
TIMECODE = re.compile(r"^\d\d:[0-5]\d:[0-5]\d:\d\d\.\d{3}$")
BILABIAL = {"p", "b", "m"}
OPEN_VOWEL = {"aa", "ae", "ah", "aw", "ay"}


def recorded_take(store, split="test"):
    """(phones, times, FAPs) of the first recorded take of ``split``."""
    from avdb.store.db import fetch_arrays
    from avdb.store.frames_io import phones_by_take

    with store.connect() as conn:
        tid = int(fetch_arrays(conn, "SELECT min(id) AS id FROM takes WHERE split = ?", (split,))["id"][0])
        f = fetch_arrays(conn, f"SELECT t_s, {', '.join(FAP_COLUMNS)} FROM fap_frames WHERE take_id = ? "
                         "ORDER BY frame", (tid,))
        phones = phones_by_take(conn, "t.id = ?", (tid,))[tid]
    return phones, f["t_s"], np.column_stack([f[c] for c in FAP_COLUMNS]).astype(float)


def in_phones(times, phones, wanted):
    m = np.zeros(len(times), bool)
    for p, a, b in phones:
        if p in wanted:
            # the middle of the phone: its target, not the transitions into and out of it
            pad = 0.25 * (b - a)
            m |= (times >= a + pad) & (times <= b - pad)
    return m


@pytest.mark.skipif(not LIVELINK.exists(), reason="the Live Link Face reference capture is not here")
def test_live_link_csv_matches_the_real_capture(built_store, tmp_path):
    from avdb.exports import export_run

    store, _ = built_store
    out = tmp_path / "take.arkit.csv"
    (res,) = export_run(store, "paper", out, take="t001_r1")
    with LIVELINK.open(newline="") as fh:
        ref = list(csv.reader(fh))
    with out.open(newline="") as fh:
        ours = list(csv.reader(fh))
    assert ours[0] == ref[0]                                    # column for column
    assert all(TIMECODE.match(r[0]) for r in ref[1:])           # the pattern is Live Link's own form
    assert len(ours) - 1 == res["frames"] and res["fps"] == 60
    rows = ours[1:]
    assert all(len(r) == len(ref[0]) for r in rows)
    assert all(TIMECODE.match(r[0]) for r in rows)
    assert {r[1] for r in rows} == {"61"} == {r[1] for r in ref[1:]}
    W = np.array([[float(v) for v in r[2:2 + 52]] for r in rows])
    assert W.min() >= 0 and W.max() <= 1 and W[:, ARKIT_NAMES.index("JawOpen")].max() > 0.3
    # the decimals are written like the capture's (10 places)
    assert all(re.fullmatch(r"\d\.\d{10}", v) for v in rows[5][2:])

    def seconds(tc):
        h, m, s, f = tc.split(":")
        return int(h) * 3600 + int(m) * 60 + int(s) + float(f) / 60
    t = np.array([seconds(r[0]) for r in rows])
    assert np.all(np.diff(t) > 0) and np.allclose(np.diff(t)[:-1], 1 / 60, atol=1e-3)


def test_timecode_form():
    from avdb.formats.arkit_csv import timecode

    assert timecode(0.0) == "00:00:00:00.000"
    assert timecode(1.5) == "00:00:01:30.000"
    assert timecode(3723.0 + 59.5 / 60) == "01:02:03:59.500"
    assert timecode(0.999999) == "00:00:01:00.000"         # rounding carries into the next frame


def test_jaw_open_follows_fap3_and_lips_close_on_bilabials(built_store):
    store, _ = built_store
    cal = arkit_calibration(store)
    phones, t, F = recorded_take(store)
    W = arkit_weights(F, cal)
    jaw, close = W[:, ARKIT_NAMES.index("JawOpen")], W[:, ARKIT_NAMES.index("MouthClose")]
    f3 = F[:, FAP_IDS.index(3)]
    order = np.argsort(f3, kind="stable")
    assert np.all(np.diff(jaw[order]) >= -1e-12)                # monotone in FAP 3
    assert np.corrcoef(jaw, f3)[0, 1] > 0.95
    assert np.all(close <= jaw + 1e-12) and W.min() >= 0 and W.max() <= 1
    apart = jaw - close
    bil, opn = in_phones(t, phones, BILABIAL), in_phones(t, phones, OPEN_VOWEL)
    assert bil.sum() > 5 and opn.sum() > 5
    assert apart[bil].mean() < 0.5 * apart[opn].mean()          # lips together on /p b m/
    assert close[bil].mean() > 0.5 * jaw[bil].mean()            # … against the jaw: MouthClose ≈ JawOpen


def test_lips_together_on_a_synthesized_take_too(built_store, tmp_path):
    from avdb.exports import run_animations

    store, _ = built_store
    (a,) = run_animations(store, "paper", take="t001_r1")
    W = arkit_weights(a.faps, a.calibration)
    apart = W[:, ARKIT_NAMES.index("JawOpen")] - W[:, ARKIT_NAMES.index("MouthClose")]
    bil, opn = in_phones(a.times, a.phones, BILABIAL), in_phones(a.times, a.phones, OPEN_VOWEL)
    assert apart[bil].mean() < apart[opn].mean()


def test_calibration_is_stored_like_the_cost_medians(built_store):
    import sqlalchemy as sa

    store, _ = built_store
    cal = arkit_calibration(store)
    assert set(cal) == set(FAP_COLUMNS)
    p1, p99 = cal["fap3"]
    assert p1 < p99
    with store.connect() as conn:
        row = conn.execute(sa.text("SELECT value_json FROM stats_cache WHERE key = :k"), {"k": KEY}).first()
        f3 = [v[0] for v in conn.exec_driver_sql(
            "SELECT fap3 FROM fap_frames f JOIN takes t ON t.id = f.take_id WHERE t.split = 'train'").all()]
    assert row is not None
    assert p1 == pytest.approx(np.percentile(f3, 1), abs=0.01) and p99 == pytest.approx(np.percentile(f3, 99), abs=0.01)
    assert arkit_calibration(store) == cal                     # read back from the cache


def test_uncaptured_faps_drive_nothing():
    """A midsagittal stream (no corner FAPs) leaves the corner channels at 0 and JawOpen intact."""
    cal = {c: [-100.0, 300.0] for c in FAP_COLUMNS}
    F = np.full((50, 15), np.nan)
    F[:, FAP_IDS.index(3)] = np.linspace(-100, 300, 50)
    W = arkit_weights(F, cal)
    corner = [ARKIT_NAMES.index(n) for n in ("MouthSmileLeft", "MouthStretchRight", "MouthLeft", "MouthFrownLeft")]
    assert np.all(W[:, corner] == 0)
    assert np.allclose(W[:, ARKIT_NAMES.index("JawOpen")], np.linspace(0, 1, 50))
    assert np.isfinite(W).all() and W.min() >= 0 and W.max() <= 1


def test_mapping_table_names_every_driven_channel():
    from avdb.retarget.arkit import DRIVEN

    table = mapping_table()
    for name in DRIVEN:
        base = re.sub(r"(Left|Right)$", "", name)
        assert base in table, name


def test_a_store_without_training_frames_says_what_to_do(store):
    from avdb.errors import StoreError

    with pytest.raises(StoreError, match="no training frames.*avdb split"):
        arkit_calibration(store)
    with store.connect() as conn:
        assert conn.exec_driver_sql("SELECT count(*) FROM stats_cache").first()[0] == 0
