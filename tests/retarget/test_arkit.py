"""ARKit weights: the Live Link Face layout of the real capture, Live Link timecodes (unique on
every frame grid), 0…1 weights, a calibration with physical floors (1 mm of jaw drift is not
JawRight 1.0), computed and stored by writing commands only, JawOpen following FAP 3 and ARKit's
lips-together semantics on demo takes."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest

from avdb.calibration import calibration_of, refresh_calibration
from avdb.config import FAP_COLUMNS, FAP_IDS
from avdb.retarget.arkit import ARKIT_NAMES, arkit_weights, mapping_table
from avdb.retarget.calibration import INPUT_NAMES, TEMPLATE_FAPU_MM, calibration_from_frames, scale_table, store_fapu_mm
from avdb.store.calibration_io import CALIBRATION_KEY

# ../shared beside the repository (a worktree sits one level deeper: the nearest ancestor holding it)
SHARED = next((p / "shared" for p in Path(__file__).resolve().parents if (p / "shared" / "data").is_dir()),
              Path("shared"))
LIVELINK = SHARED / "data" / "formats" / "livelinkface" / "alex_rom_3_first60.csv"
TIMECODE = re.compile(r"^\d\d:[0-5]\d:[0-5]\d:\d\d\.\d{3}$")
BILABIAL = {"p", "b", "m"}
OPEN_VOWEL = {"aa", "ae", "ah", "aw", "ay"}


@pytest.fixture
def rng():
    return np.random.default_rng(0)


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
    assert np.all(np.diff(t) > 0) and np.allclose(np.diff(t), 1 / 60, atol=1e-3)    # the last frame too
    assert len({r[0] for r in rows}) == len(rows)                 # unique timecodes
    assert len(rows) == int(np.floor(duration_of(store, "t001_r1") * 60)) + 1     # the frame grid k / 60


def duration_of(store, take):
    from avdb.store.db import fetch_arrays

    with store.connect() as conn:
        return float(fetch_arrays(conn, "SELECT duration_s FROM takes WHERE name = ?", (take,))["duration_s"][0])


def test_timecode_form():
    from avdb.formats.arkit_csv import timecode

    assert timecode(0.0) == "00:00:00:00.000"
    assert timecode(1.5) == "00:00:01:30.000"
    assert timecode(3723.0 + 59.5 / 60) == "01:02:03:59.500"
    assert timecode(0.999999) == "00:00:01:00.000"         # rounding carries into the next frame


@pytest.mark.parametrize("fps", [24, 25, 29.97, 30, 60, 75, 100])
def test_timecodes_are_unique_and_increasing_on_every_frame_grid(fps):
    """Every frame of an export at ``fps`` gets its own Live Link timecode (ctrl.py-like readers
    key each row on its timecode: two equal ones put two rows on one frame)."""
    from avdb.formats.animation import frame_times
    from avdb.formats.arkit_csv import timecode

    duration = 187.4321
    t = frame_times(duration, fps)
    codes = [timecode(float(x)) for x in t]
    assert len(set(codes)) == len(codes) == int(np.floor(duration * fps)) + 1

    def seconds(tc):
        h, m, s_, f = tc.split(":")
        return int(h) * 3600 + int(m) * 60 + int(s_) + float(f) / 60
    back = np.array([seconds(c) for c in codes])
    assert np.all(np.diff(back) > 0) and np.allclose(back, t, atol=1e-3 / 60 + 1e-9)


def test_jaw_open_follows_fap3_and_lips_close_on_bilabials(built_store):
    store, _ = built_store
    cal = calibration_of(store)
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
    assert apart[bil].mean() < 0.5 * apart[opn].mean()          # lips together on /p b m/, from the FAPs alone
    assert close[bil].mean() > 0.5 * jaw[bil].mean()            # … against the jaw: MouthClose ≈ JawOpen


def test_lips_together_on_a_synthesized_take_too(built_store, tmp_path):
    from avdb.exports import run_animations
    from avdb.retarget.mouth import closure_mask

    store, _ = built_store
    (a,) = run_animations(store, "paper", take="t001_r1")
    W = arkit_weights(a.faps, a.calibration)
    apart = W[:, ARKIT_NAMES.index("JawOpen")] - W[:, ARKIT_NAMES.index("MouthClose")]
    bil, opn = in_phones(a.times, a.phones, BILABIAL), in_phones(a.times, a.phones, OPEN_VOWEL)
    assert apart[bil].mean() < apart[opn].mean()
    # with the phones' closures (what the exports use) the lips are shut over every closure, and only there
    shut = closure_mask(a.phones, a.times)
    Wp = arkit_weights(a.faps, a.calibration, closed=shut)
    apart_p = Wp[:, ARKIT_NAMES.index("JawOpen")] - Wp[:, ARKIT_NAMES.index("MouthClose")]
    assert np.all(apart_p[shut] == 0) and np.array_equal(apart_p[~shut], apart[~shut])
    assert np.array_equal(np.delete(Wp, ARKIT_NAMES.index("MouthClose"), 1),
                          np.delete(W, ARKIT_NAMES.index("MouthClose"), 1))   # nothing else changes


def drift_corpus(rng, *, jaw_mm: float, shift_mm: float, n: int = 4000) -> np.ndarray:
    """Training frames of a talker who opens the jaw up to ``jaw_mm`` and lets it drift sideways
    by about ``shift_mm`` (template FAPU), every other FAP near rest."""
    F = rng.normal(0.0, 2.0, size=(n, len(FAP_IDS)))
    F[:, FAP_IDS.index(3)] = rng.uniform(0, jaw_mm, n) / TEMPLATE_FAPU_MM["MNS"]
    F[:, FAP_IDS.index(15)] = rng.uniform(-shift_mm, shift_mm, n) / TEMPLATE_FAPU_MM["MW"]
    return F


def test_a_channel_reads_one_only_at_a_full_displacement_on_the_face(rng):
    """1 mm of jaw drift is JawRight 0.1, not 1.0 (the floor: 10 mm of lateral excursion), while
    the jaw's opening in speech, larger than its floor, reads 1.0 at the corpus's 99th percentile."""
    cal = calibration_from_frames(drift_corpus(rng, jaw_mm=12.0, shift_mm=1.0))
    mw, mns = TEMPLATE_FAPU_MM["MW"], TEMPLATE_FAPU_MM["MNS"]
    F = np.zeros((4, len(FAP_IDS)))
    F[:, FAP_IDS.index(15)] = np.array([1.0, -1.0, 10.0, 20.0]) / mw
    F[:, FAP_IDS.index(3)] = np.array([0.5, 6.0, 11.88, 30.0]) / mns
    W = arkit_weights(F, cal)
    right, left, jaw = (W[:, ARKIT_NAMES.index(n)] for n in ("JawRight", "JawLeft", "JawOpen"))
    assert right[0] == pytest.approx(0.1, abs=1e-3) and left[1] == pytest.approx(0.1, abs=1e-3)
    assert right[2] == pytest.approx(1.0) and right[3] == 1.0 and left[0] == 0 and right[1] == 0
    assert jaw[2] == pytest.approx(1.0, abs=0.01) and jaw[1] == pytest.approx(0.5, abs=0.01) and jaw[3] == 1.0
    rows = {r["input"]: r for r in scale_table(cal)}
    assert rows["jaw_right"]["from"] == "floor" and rows["jaw_right"]["scale_mm"] == pytest.approx(10.0, abs=1e-3)
    assert rows["jaw_open"]["from"] == "corpus" and rows["jaw_open"]["scale_mm"] == pytest.approx(11.88, rel=0.01)


def test_a_nearly_still_corpus_is_not_stretched_onto_the_whole_range(rng):
    """A talker whose jaw moves 0.5 mm (a still face) does not get JawOpen 1.0 for it: the floor
    (5 mm) holds the range, and every channel stays nearly 0."""
    F = drift_corpus(rng, jaw_mm=0.5, shift_mm=0.3)
    W = arkit_weights(F, calibration_from_frames(F))
    assert W[:, ARKIT_NAMES.index("JawOpen")].max() <= 0.1 + 1e-9
    assert W.max() < 0.15


def test_floors_follow_the_talkers_fapu(rng):
    """The floor is millimetres on the face: a talker with half the mouth width (MW) needs twice
    the FAPU of FAP 15 for the same JawRight."""
    F = drift_corpus(rng, jaw_mm=8.0, shift_mm=1.0)
    a = calibration_from_frames(F, fapu_mm=store_fapu_mm(np.array([0.03]), np.array([0.05])))
    b = calibration_from_frames(F, fapu_mm=store_fapu_mm(np.array([0.03]), np.array([0.025])))
    assert b["scale"]["jaw_right"] == pytest.approx(2 * a["scale"]["jaw_right"])
    assert store_fapu_mm(None, np.array([np.nan])) == TEMPLATE_FAPU_MM


def test_lips_part_where_this_stores_lips_part(rng):
    """``contact``: the median lip compression (f51 + f52) at the corpus's bilabial releases; lips
    less pressed than that are apart, more pressed are together (MouthClose = JawOpen)."""
    F = drift_corpus(rng, jaw_mm=8.0, shift_mm=1.0)
    R = np.zeros((5, len(FAP_IDS)))
    R[:, FAP_IDS.index(51)] = [40, 50, 60, 70, 80]
    R[:, FAP_IDS.index(52)] = 40
    cal = calibration_from_frames(F, releases=R)
    assert cal["contact"] == pytest.approx(100.0) and cal["releases"] == 5
    X = np.zeros((3, len(FAP_IDS)))
    X[:, FAP_IDS.index(3)] = 100.0
    X[:, FAP_IDS.index(51)] = [80.0, 60.0, 20.0]                # pressed, at contact, parted
    X[:, FAP_IDS.index(52)] = 40.0
    W = arkit_weights(X, cal)
    jaw, close = W[:, ARKIT_NAMES.index("JawOpen")], W[:, ARKIT_NAMES.index("MouthClose")]
    assert close[0] == pytest.approx(jaw[0]) and close[1] == pytest.approx(jaw[1]) and close[2] < jaw[2]
    assert calibration_from_frames(F)["contact"] == 0.0           # no releases known: the rest pose


def test_calibration_is_computed_by_writing_commands_and_read_only_elsewhere(built_store, tmp_path):
    """refresh_calibration stores it (the writing commands call it); calibration_of reads it back, and
    on a store without a current one computes it in memory and leaves the file untouched."""
    import shutil

    import sqlalchemy as sa

    from avdb.store.db import Store

    store, _ = built_store
    store.close()
    copy = tmp_path / "copy.duckdb"
    shutil.copy(store.path, copy)
    other = Store(copy)
    try:
        with other.begin() as conn:
            conn.execute(sa.text("DELETE FROM stats_cache WHERE key = :k"), {"k": CALIBRATION_KEY})
        other.close()
        before = copy.read_bytes()
        cal = calibration_of(other)                    # read-only: computed in memory
        other.close()
        assert copy.read_bytes() == before
        assert set(cal["scale"]) == set(INPUT_NAMES) and cal["frames"] > 1000 and cal["releases"] > 5
        with other.begin() as conn:
            stored = refresh_calibration(conn)
        assert stored == cal
        with other.connect() as conn:
            row = conn.execute(sa.text("SELECT value_json FROM stats_cache WHERE key = :k"),
                               {"k": CALIBRATION_KEY}).first()
            f3 = [v[0] for v in conn.exec_driver_sql(
                "SELECT fap3 FROM fap_frames f JOIN takes t ON t.id = f.take_id WHERE t.split = 'train'").all()]
        assert row is not None
        assert cal["range"]["fap3"] == [pytest.approx(min(f3), abs=1e-3), pytest.approx(max(f3), abs=1e-3)]
        assert cal["quantile"]["jaw_open"] == pytest.approx(np.percentile(f3, 99), abs=0.01)
        assert calibration_of(other) == cal
    finally:
        other.close()


def test_uncaptured_faps_drive_nothing(rng):
    """A midsagittal stream (no corner FAPs) leaves the corner channels at 0 and JawOpen intact."""
    train = np.full((500, 15), np.nan)
    train[:, FAP_IDS.index(3)] = np.linspace(0, 300, 500)
    cal = calibration_from_frames(train)
    assert cal["range"]["fap53"] is None and cal["quantile"]["corner_l_out"] is None
    F = np.full((50, 15), np.nan)
    F[:, FAP_IDS.index(3)] = np.linspace(0, 297, 50)
    W = arkit_weights(F, cal)
    corner = [ARKIT_NAMES.index(n) for n in ("MouthSmileLeft", "MouthStretchRight", "MouthLeft", "MouthFrownLeft")]
    assert np.all(W[:, corner] == 0)
    assert np.allclose(W[:, ARKIT_NAMES.index("JawOpen")], np.linspace(0, 1, 50), atol=1e-9)
    assert np.isfinite(W).all() and W.min() >= 0 and W.max() <= 1


def test_mapping_table_names_every_driven_channel():
    from avdb.retarget.arkit import DRIVEN

    table = mapping_table()
    for name in DRIVEN:
        base = re.sub(r"(Left|Right)$", "", name)
        assert base in table, name


def test_a_stale_calibration_is_one_clear_error():
    from avdb.errors import StoreError

    with pytest.raises(StoreError, match="not one of this avdb version"):
        arkit_weights(np.zeros((3, 15)), {c: [-1.0, 1.0] for c in FAP_COLUMNS})


def test_a_store_without_training_frames_says_what_to_do(store):
    from avdb.errors import StoreError

    with pytest.raises(StoreError, match="no training frames.*avdb split"):
        calibration_of(store)
    with store.begin() as conn:
        assert refresh_calibration(conn) is None                 # a writing command before the split: nothing
    with store.connect() as conn:
        assert conn.exec_driver_sql("SELECT count(*) FROM stats_cache").first()[0] == 0
