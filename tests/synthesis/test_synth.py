"""Unit selection end to end on a real store built from the demo talker."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import FAP_COLUMNS, replace
from avdb.errors import InputError, StoreError
from avdb.evaluate.metrics import cc
from avdb.select.lockstep import build_selector
from avdb.select.methods import method_config
from avdb.synthesis.synthesizer import synth_file, synth_split

PAPER = method_config("paper")


def recorded(store, take):
    with store.connect() as conn:
        rows = conn.exec_driver_sql(
            f"SELECT {', '.join(FAP_COLUMNS)} FROM fap_frames f JOIN takes t ON t.id = f.take_id "
            "WHERE t.name = ? ORDER BY frame", (take,)).fetchall()
    return np.array(rows, float)


def test_training_take_resynthesizes_itself(built_store, demo_corpus):
    store, _ = built_store
    r = synth_file(store, demo_corpus / "s002_r1.wav", demo_corpus / "s002_r1.TextGrid", cfg=PAPER)
    sel, u = r.selection, r.units
    with store.connect() as conn:
        tid = conn.exec_driver_sql("SELECT id FROM takes WHERE name = 's002_r1'").scalar()
    assert (u.take_id[sel.rows] == tid).all()
    assert list(u.idx[sel.rows]) == list(range(len(sel.rows)))
    assert np.allclose(sel.join_cost[1:], 0.0)
    rec = recorded(store, "s002_r1")
    n = min(len(rec), len(r.times))
    assert np.nanmin(cc(sel.frames[:n], rec[:n])) > 0.99


def test_alpha_one_is_pure_target_and_zero_pure_join(built_store, demo_corpus):
    store, _ = built_store
    wav, tg = demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"
    a1 = synth_file(store, wav, tg, cfg=replace(PAPER, alpha=1.0))
    a0 = synth_file(store, wav, tg, cfg=replace(PAPER, alpha=0.0))
    assert np.all(a1.selection.join_cost == 0)          # join costs carry no weight at α = 1
    assert np.all(a0.selection.target_cost == 0)        # target costs carry no weight at α = 0
    # α = 1 picks, at every step, the candidate with the lowest target cost
    with store.connect() as conn:
        sel = build_selector(conn, replace(PAPER, alpha=1.0))
        b = sel.stack([a1.targets])
        c = sel.lattice(b, sel.candidates(b))
        q, row, cost = c.q, c.row, c.cost
    for j in range(len(a1.targets)):
        assert a1.selection.rows[j] == row[q == j][np.argmin(cost[q == j])]
    # α = 0 finds a path whose joins are never worse than the pure-target path's
    def joins(res):
        u = res.units
        r = res.selection.rows
        d = np.linalg.norm(np.nan_to_num(u.fap_last[r[:-1]] - u.fap_first[r[1:]]), axis=1)
        return np.where(u.next_row[r[:-1]] == r[1:], 0.0, d).sum()
    assert joins(a0) <= joins(a1)


def test_split_synthesis_never_uses_the_takes_own_units(built_store):
    store, _ = built_store
    with store.connect() as conn:
        own = conn.exec_driver_sql("""SELECT count(*) FROM synth_units su JOIN units u ON u.id = su.unit_id
            JOIN synth_runs r ON r.id = su.run_id WHERE r.name = 'paper' AND u.take_id = su.take_id""").scalar()
        split = conn.exec_driver_sql("""SELECT DISTINCT t.split FROM synth_units su JOIN units u ON u.id = su.unit_id
            JOIN takes t ON t.id = u.take_id""").fetchall()
    assert own == 0 and split == [("train",)]


def test_other_sample_rate_is_resampled(built_store, demo_corpus, tmp_path):
    import soundfile as sf

    from avdb.corpus.audio import resample

    store, _ = built_store
    y, sr = sf.read(demo_corpus / "t001_r1.wav")
    sf.write(tmp_path / "x.wav", np.column_stack([resample(y, sr, 44100)] * 2), 44100)
    base = synth_file(store, demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid", cfg=PAPER)
    r = synth_file(store, tmp_path / "x.wav", demo_corpus / "t001_r1.TextGrid", cfg=PAPER)
    assert r.source_rate == 44100
    assert np.mean(r.selection.rows == base.selection.rows) > 0.8


def test_labels_that_do_not_cover_the_audio(built_store, demo_corpus, tmp_path):
    from avdb.corpus.labels import read_textgrid, write_textgrid

    store, _ = built_store
    lf = read_textgrid(demo_corpus / "t001_r1.TextGrid")
    ph = lf.tier("phones")[:-3]
    write_textgrid(tmp_path / "short.TextGrid", {"phones": ph}, xmax=ph[-1].end_s)
    with pytest.raises(InputError, match=r"short.TextGrid \(tier 'phones'\): phones cover 0.000–.* but the audio lasts"):
        synth_file(store, demo_corpus / "t001_r1.wav", tmp_path / "short.TextGrid", cfg=PAPER)


def test_unseen_phones_back_off_and_are_counted(built_store, demo_corpus, tmp_path):
    from avdb.corpus.labels import Interval, read_textgrid, write_textgrid

    store, _ = built_store
    ph = read_textgrid(demo_corpus / "t001_r1.TextGrid").tier("phones")
    ph = [Interval(iv.start_s, iv.end_s, "XQ" if k in (3, 5) else iv.label) for k, iv in enumerate(ph)]
    write_textgrid(tmp_path / "odd.TextGrid", {"phones": ph}, xmax=ph[-1].end_s)
    r = synth_file(store, demo_corpus / "t001_r1.wav", tmp_path / "odd.TextGrid", cfg=PAPER)
    assert r.backoff_targets == 2
    assert list(r.selection.backoff[[3, 5]]) == [2, 2]
    assert np.isfinite(r.selection.frames[:, 0]).all()


def test_mfa_ipa_labels_synthesize_as_their_arpabet(built_store, demo_corpus, tmp_path):
    """A TextGrid from the Montreal Forced Aligner's IPA models (``ɑ``, ``aj``, ``tʲ``, empty
    pauses) used to be refused as "not phones of the corpus"; its phones are the same ones."""
    from avdb.corpus.labels import Interval, read_textgrid, write_textgrid
    from tests.mfa import as_mfa_ipa

    store, _ = built_store
    ph = read_textgrid(demo_corpus / "t001_r1.TextGrid").tier("phones")
    ipa = [Interval(iv.start_s, iv.end_s, as_mfa_ipa(iv.label)) for iv in ph]
    assert sum(not iv.label.isascii() for iv in ipa) >= len(ipa) // 3        # plainly IPA
    write_textgrid(tmp_path / "mfa.TextGrid", {"phones": ipa}, xmax=ph[-1].end_s)
    base = synth_file(store, demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid", cfg=PAPER)
    r = synth_file(store, demo_corpus / "t001_r1.wav", tmp_path / "mfa.TextGrid", cfg=PAPER)
    assert r.backoff_targets == base.backoff_targets == 0
    np.testing.assert_array_equal(r.selection.rows, base.selection.rows)
    np.testing.assert_array_equal(r.selection.frames, base.selection.frames)


def test_store_without_training_units_is_a_clear_error(tmp_path, session_copy):
    from avdb.importer import import_path
    from avdb.store import init_store

    store = init_store(tmp_path / "none.duckdb")
    import_path(store, session_copy())
    with store.begin() as conn:
        conn.exec_driver_sql("UPDATE takes SET split = 'none'")
    with pytest.raises(StoreError, match="no training units"):
        synth_split(store, "validation", cfg=PAPER)


def test_each_stored_unit_carries_the_running_total_of_its_path(built_store):
    """synth_units.running_cost: the path's cost up to and including each unit (issue 27), so the
    last unit of a take holds the whole path's cost and a step up shows where it got expensive."""
    store, _ = built_store
    with store.connect() as conn:
        rows = conn.exec_driver_sql("""SELECT su.take_id, su.target_cost, su.join_cost, su.running_cost
            FROM synth_units su JOIN synth_runs r ON r.id = su.run_id WHERE r.name = 'paper'
            ORDER BY su.take_id, su.target_idx""").fetchall()
    assert rows
    takes = {}
    for take, tc, jc, run in rows:
        takes.setdefault(take, []).append((tc, jc, run))
    for units in takes.values():
        steps = np.array([tc + jc for tc, jc, _ in units])
        running = np.array([run for _, _, run in units])
        np.testing.assert_allclose(running, np.cumsum(steps), rtol=1e-9, atol=1e-12)
        assert (np.diff(running) >= 0).all() and running[0] == pytest.approx(units[0][0])


def test_the_json_output_gives_each_unit_its_running_total(built_store, demo_corpus, tmp_path):
    import json

    from avdb.synthesis.output import write_stream

    store, _ = built_store
    r = synth_file(store, demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid", cfg=PAPER)
    write_stream(tmp_path / "t.json", r, PAPER, name="t")
    units = json.loads((tmp_path / "t.json").read_text(encoding="utf-8"))["units"]
    assert len(units) == len(r.selection.rows)
    total = 0.0
    for u, tc, jc in zip(units, r.selection.target_cost, r.selection.join_cost):
        total += tc + jc
        assert u["running_cost"] == pytest.approx(round(total, 4), abs=1e-4)
    assert units[-1]["running_cost"] == pytest.approx(r.selection.total, abs=1e-3)


def test_a_real_mfa_textgrid_animates_its_voice(built_store, tmp_path):
    """The shared MFA test recording with MFA's own IPA TextGrid, through the command line."""
    from tests.cli_runner import run_avdb
    from tests.conftest import REAL

    voices = REAL.parent / "voices"
    if not (voices / "mfa_michael.mfa.TextGrid").exists():
        pytest.skip("../shared/data/voices is not present")
    store, _ = built_store
    db = store.path
    store.close()                                  # the command opens it itself
    out = tmp_path / "michael.arkit.csv"
    r = run_avdb("synth", voices / "mfa_michael.wav", "--labels", voices / "mfa_michael.mfa.TextGrid",
                 "-o", out, "--db", db)
    assert r.returncode == 0, r.stderr
    assert "for 18 phones" in r.stdout and out.stat().st_size > 0
