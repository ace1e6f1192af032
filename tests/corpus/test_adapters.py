"""Real articulography samples (../shared/data/real): HPRC, MOCHA-TIMIT, XRMB. Skipped when absent."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import REAL

pytestmark = pytest.mark.skipif(not REAL.exists(), reason="../shared/data/real is not present")

EXPECTED = {  # format: (session, takes, mocap frames, rate, phones, FAPs captured)
    "hprc": ("hprc-M01", 1, 270, 100.0, 30, {3, 14, 15, 16, 17, 51, 52, 53, 59}),
    "mocha": ("mocha-fsew0", 1, 966, 500.0, 18, {3, 14, 16, 17, 51, 52}),
    "xrmb": ("xrmb-jw11", 1, 730, 145.645, 19, {3, 14, 16, 17, 51, 52}),
}
ALL_FAPS = {3, 14, 15, 16, 17, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60}


@pytest.fixture(scope="module")
def real_store(tmp_path_factory):
    from avdb.importer import import_path
    from avdb.store import init_store

    store = init_store(tmp_path_factory.mktemp("real") / "real.duckdb")
    messages = {fmt: import_path(store, REAL / fmt).message for fmt in EXPECTED}
    return store, messages


@pytest.mark.parametrize("fmt", sorted(EXPECTED))
def test_sample_imports_with_documented_shape(real_store, fmt):
    store, _ = real_store
    name, takes, frames, rate, phones, captured = EXPECTED[fmt]
    with store.connect() as conn:
        row = conn.exec_driver_sql("SELECT id, mocap_rate, format, fapu_source FROM sessions WHERE name = ?",
                                   (name,)).first()
        assert row is not None and row[2] == fmt and "default" in row[3]
        assert row[1] == pytest.approx(rate, abs=1e-2)
        sid = row[0]
        n_takes = conn.exec_driver_sql("SELECT count(*) FROM takes WHERE session_id = ?", (sid,)).scalar()
        n_frames = conn.exec_driver_sql("SELECT count(*) FROM fap_frames f JOIN takes t ON t.id = f.take_id "
                                        "WHERE t.session_id = ?", (sid,)).scalar()
        n_phones = conn.exec_driver_sql("SELECT count(*) FROM phones p JOIN takes t ON t.id = p.take_id "
                                        "WHERE t.session_id = ?", (sid,)).scalar()
        counts = conn.exec_driver_sql("SELECT " + ", ".join(f"count(fap{f})" for f in sorted(ALL_FAPS))
                                      + " FROM fap_frames f JOIN takes t ON t.id = f.take_id WHERE t.session_id = ?",
                                      (sid,)).first()
    assert (n_takes, n_frames, n_phones) == (takes, frames, phones)
    have = {f for f, c in zip(sorted(ALL_FAPS), counts) if c}
    assert have == captured
    assert all(c == frames for f, c in zip(sorted(ALL_FAPS), counts) if f in captured)


def test_corpus_symbols_are_kept_and_normalised(real_store):
    store, _ = real_store
    with store.connect() as conn:
        rows = dict(conn.exec_driver_sql("SELECT DISTINCT label, phone FROM phones").fetchall())
    assert rows["AH0"] == "ah" and rows["sp"] == "sil"      # HPRC ARPAbet with stress
    assert rows["ii"] == "iy" and rows["@"] == "ax" and rows["breath"] == "sil"   # MOCHA
    assert rows["a"] in ("aa", "ae")                        # XRMB 'a' (and MOCHA 'a')


def test_mocha_labels_past_the_track_are_clipped_with_a_warning(real_store):
    store, messages = real_store
    assert "warning: fsew0_001: labels end at 2.200 s but the motion track at 1.932 s" in messages["mocha"]
    with store.connect() as conn:
        end = conn.exec_driver_sql("SELECT max(p.end_s) FROM phones p JOIN takes t ON t.id = p.take_id "
                                   "WHERE t.name = 'fsew0_001'").scalar()
    assert end == pytest.approx(1.932, abs=2e-3)


def test_lip_aperture_is_smallest_in_bilabials(real_store):
    store, _ = real_store
    with store.connect() as conn:
        f = np.array(conn.exec_driver_sql("SELECT t_s, fap51, fap52 FROM fap_frames fr JOIN takes t "
                                          "ON t.id = fr.take_id WHERE t.name = 'M01_B01_S01_R01_N' ORDER BY frame").fetchall())
        ph = conn.exec_driver_sql("SELECT label, start_s, end_s FROM phones p JOIN takes t ON t.id = p.take_id "
                                  "WHERE t.name = 'M01_B01_S01_R01_N' ORDER BY idx").fetchall()
    # aperture change: upper lip down (FAP 51 +) and lower lip up (FAP 52 +) both close the mouth
    closing = f[:, 1] + f[:, 2]
    speech = [(lab, a, b) for lab, a, b in ph if lab not in ("sp", "sil")]
    per_phone = {}
    for lab, a, b in speech:
        m = (f[:, 0] >= a) & (f[:, 0] < b)
        if m.any():
            per_phone.setdefault(lab.rstrip("012"), []).append(closing[m].max())
    bilabial = max(max(v) for k, v in per_phone.items() if k in ("B", "M", "P"))
    others = [np.mean(v) for k, v in per_phone.items() if k not in ("B", "M", "P")]
    assert bilabial > np.percentile(others, 90)


def test_synth_of_an_imported_take_reproduces_it(real_store, tmp_path):
    from avdb.config import FAP_COLUMNS
    from avdb.corpus.adapters.hprc import hprc_audio
    from avdb.corpus.audio import write_wav
    from avdb.corpus.labels import Interval, write_textgrid
    from avdb.evaluate.metrics import cc
    from avdb.select.methods import method_config
    from avdb.store.corpus_ops import paper_split
    from avdb.synthesis.synthesizer import synth_file

    store, _ = real_store
    with store.begin() as conn:
        paper_split(conn)                                    # each sentence recorded once → train
        ph = conn.exec_driver_sql("SELECT label, start_s, end_s FROM phones p JOIN takes t ON t.id = p.take_id "
                                  "WHERE t.name = 'M01_B01_S01_R01_N' ORDER BY idx").fetchall()
        rec = np.array(conn.exec_driver_sql(f"SELECT {', '.join(FAP_COLUMNS)} FROM fap_frames f JOIN takes t ON "
                                            "t.id = f.take_id WHERE t.name = 'M01_B01_S01_R01_N' ORDER BY frame").fetchall(),
                       dtype=float)
    y, sr = hprc_audio(REAL / "hprc" / "M01_B01_S01_R01_N.mat")
    write_wav(tmp_path / "m01.wav", y / np.abs(y).max() * 0.9, sr)
    ivs = [Interval(a, b, lab) for lab, a, b in ph]
    write_textgrid(tmp_path / "m01.TextGrid", {"phones": ivs}, xmax=ivs[-1].end_s)
    cfg = method_config("paper")
    from avdb.config import replace
    r = synth_file(store, tmp_path / "m01.wav", tmp_path / "m01.TextGrid", cfg=replace(cfg, fps=100.0))
    n = min(len(rec), len(r.times))
    c = cc(r.selection.frames[:n], rec[:n])
    got = c[np.isfinite(c)]
    assert len(got) == 9 and got.min() > 0.99
    assert np.isnan(r.selection.frames[:, FAP_COLUMNS.index("fap54")]).all()   # not captured stays NULL
