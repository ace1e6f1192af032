"""Self-labelling (issue 17): sessions with transcripts only import with --align.

The demo talker's generator knows the true phone boundaries; its TextGrids are removed and avdb
labels the takes itself from takes.tsv's text, trained from a flat start.
"""

from __future__ import annotations

import itertools
import shutil

import numpy as np
import pytest

from avdb.errors import AvdbError, InputError
from tests.cli_runner import run_avdb
from tests.conftest import own_copy


def _text_only(src, dest, *, keep_textgrids=()):
    """A copy of the session folder ``src`` without its TextGrids (except ``keep_textgrids``)."""
    dest.mkdir()
    for p in src.iterdir():
        if p.suffix == ".TextGrid" and p.stem not in keep_textgrids:
            continue
        if p.name.endswith(".faps.csv"):
            continue
        shutil.copy(p, dest / p.name)
    return dest


def _restrict_tsv(folder):
    """Keep only the takes.tsv rows whose WAV is in ``folder``."""
    lines = (folder / "takes.tsv").read_text(encoding="utf-8").splitlines()
    keep = [lines[0]] + [ln for ln in lines[1:] if (folder / f"{ln.split(chr(9))[0]}.wav").exists()]
    (folder / "takes.tsv").write_text("\n".join(keep) + "\n", encoding="utf-8")


@pytest.fixture(scope="module")
def aligned(tmp_path_factory, demo_corpus):
    """The demo session imported with --align (no TextGrids), split, synthesized and evaluated."""
    from avdb.evaluate.run import evaluate_run
    from avdb.importer import import_path
    from avdb.select.methods import method_config
    from avdb.store import init_store
    from avdb.store.corpus_ops import paper_split
    from avdb.synthesis.synthesizer import synth_split

    folder = _text_only(demo_corpus, tmp_path_factory.mktemp("textonly") / "demo")
    store = init_store(tmp_path_factory.mktemp("aligned") / "avdb.duckdb")
    lines = []
    result = import_path(store, folder, align=True, say=lines.append)
    with store.begin() as conn:
        paper_split(conn)
    synth_split(store, "test", run="paper", cfg=method_config("paper"))
    return store, folder, result, lines, evaluate_run(store, "paper")


def test_self_labelled_boundaries_land_near_the_generators_truth(aligned, demo_corpus):
    from avdb.evaluate.labels import evaluate_reference

    store, _, result, _, _ = aligned
    assert result.status == "imported"
    res = evaluate_reference(store, demo_corpus)
    assert res["unmatched_phones"] == 0                  # every true phone is there, in order
    assert res["within_20ms"] >= 0.7 and res["within_50ms"] >= 0.9, res   # measured 0.80 / 0.96 (14 takes)
    assert res["mean_ms"] < 25 and list(res["by_source"]) == ["aligned"]
    cls = res["by_class"]                                 # where the boundaries drift, per phone class
    assert {"alveolar", "bilabial", "front_vowel"} <= set(cls) and sum(c["boundaries"] for c in cls.values()) == res["boundaries"]
    assert all(abs(c["start_ms"]) < 50 and abs(c["end_ms"]) < 50 for c in cls.values())


def test_test_split_synthesis_from_self_labels_scores_close_to_true_labels(aligned, built_store):
    _, _, _, _, ev = aligned
    _, true_ev = built_store
    cc_self, cc_true = ev["splits"]["test"]["cc_mean"], true_ev["splits"]["test"]["cc_mean"]
    assert cc_self > 0.3 and abs(cc_self - cc_true) <= 0.05, (cc_self, cc_true)


def test_phones_are_stored_as_aligned_with_words_and_info_says_so(aligned, demo_corpus):
    from avdb.store.corpus_ops import corpus_info

    store, folder, result, lines, _ = aligned
    with store.connect() as conn:
        sources = dict(conn.exec_driver_sql("SELECT source, count(*) FROM phones GROUP BY source").fetchall())
        words = conn.exec_driver_sql("SELECT w.label FROM words w JOIN takes t ON t.id = w.take_id "
                                     "WHERE t.name = 's002_r3' AND w.label <> '' ORDER BY w.idx").fetchall()
        neutral = conn.exec_driver_sql("SELECT p.phone FROM phones p JOIN takes t ON t.id = p.take_id "
                                       "WHERE t.name = 'neutral'").fetchall()
        units = conn.exec_driver_sql("SELECT count(*) FROM units").scalar()
        phones = conn.exec_driver_sql("SELECT count(*) FROM phones").scalar()
        info = corpus_info(conn)
    text = next(ln.split("\t")[3] for ln in (demo_corpus / "takes.tsv").read_text().splitlines()
                if ln.startswith("s002_r3\t"))
    assert list(sources) == ["aligned"]
    assert [w for (w,) in words] == text.split()
    assert neutral == [("sil",)]                          # the neutral take without text is silence
    assert units == phones > 0                            # units built as for a labelled session
    assert info["labels"] == {"demo": "aligned"}
    assert "neutral" in result.message and "labelled" in result.message
    assert any("log-likelihood" in ln and "round" in ln for ln in lines)   # progress: round, likelihood


def test_unchanged_session_is_a_no_op_and_featurize_keeps_the_aligned_labels(aligned):
    from avdb.importer import import_path, refresh_features

    store, folder, *_ = aligned
    again = import_path(store, folder, align=True)
    assert again.status == "unchanged"
    with store.connect() as conn:
        before = conn.exec_driver_sql("SELECT take_id, idx, phone, start_s FROM phones ORDER BY ALL").fetchall()
    assert refresh_features(store) == [f"featurized session 'demo': {len(set(r[0] for r in before))} takes"]
    with store.connect() as conn:
        after = conn.exec_driver_sql("SELECT take_id, idx, phone, start_s FROM phones ORDER BY ALL").fetchall()
        units = conn.exec_driver_sql("SELECT count(*) FROM units").scalar()
    assert after == before and units == len(before)


def test_exported_textgrids_reimport_with_replace(aligned, tmp_path):
    from avdb.align.export import export_labels
    from avdb.importer import import_path
    from avdb.store import init_store

    store, folder, *_ = aligned
    res = export_labels(store, tmp_path / "tg", session="demo")
    assert res["files"] == len(list(folder.glob("*.wav")))
    copy = tmp_path / "demo"
    shutil.copytree(folder, copy)
    for p in (tmp_path / "tg").glob("*.TextGrid"):
        shutil.copy(p, copy / p.name)
    other = init_store(tmp_path / "b.duckdb")
    import_path(other, copy)                             # plain import: the TextGrids are the labels now
    q = "SELECT t.name, p.idx, p.phone, p.start_s, p.end_s FROM phones p JOIN takes t ON t.id = p.take_id ORDER BY ALL"
    with store.connect() as conn:
        a = conn.exec_driver_sql(q).fetchall()
    with other.connect() as conn:
        b = conn.exec_driver_sql(q).fetchall()
        sources = {r[0] for r in conn.exec_driver_sql("SELECT DISTINCT source FROM phones").fetchall()}
    assert [r[:3] for r in a] == [r[:3] for r in b] and sources == {"textgrid"}
    np.testing.assert_allclose([r[3:] for r in a], [r[3:] for r in b], atol=1e-5)
    with pytest.raises(InputError, match="--replace"):
        import_path(store, copy)                          # into the aligned store: changed content
    mine = own_copy(store, tmp_path)                      # replaced in a copy: the module's store stays aligned
    assert import_path(mine, copy, replace=True).status == "replaced"
    mine.close()


def test_mixed_session_keeps_its_textgrids_and_aligns_the_rest(session_copy, demo_corpus, store):
    from avdb.corpus.labels import read_textgrid
    from avdb.evaluate.labels import evaluate_reference
    from avdb.importer import import_path
    from avdb.store.corpus_ops import corpus_info

    takes = ("neutral", "s001_r1", "s001_r2", "s001_r3", "s002_r1", "s002_r2", "s003_r1", "s003_r2")
    folder = session_copy(takes, name="mixed")
    shutil.copy(demo_corpus / "takes.tsv", folder / "takes.tsv")
    _restrict_tsv(folder)
    for t in ("s002_r1", "s002_r2", "s003_r2"):
        (folder / f"{t}.TextGrid").unlink()
    lines = []
    import_path(store, folder, align=True, say=lines.append)
    assert any("labelled takes seed the models" in ln for ln in lines)
    with store.connect() as conn:
        src = dict(conn.exec_driver_sql("SELECT t.name, any_value(p.source) FROM phones p JOIN takes t "
                                        "ON t.id = p.take_id GROUP BY t.name").fetchall())
        kept = conn.exec_driver_sql("SELECT p.label, p.start_s, p.end_s FROM phones p JOIN takes t ON t.id = p.take_id "
                                    "WHERE t.name = 's001_r1' ORDER BY p.idx").fetchall()
        info = corpus_info(conn)
    assert {t for t, s in src.items() if s == "aligned"} == {"s002_r1", "s002_r2", "s003_r2"}
    true = read_textgrid(demo_corpus / "s001_r1.TextGrid").tier("phones")
    assert kept == [(iv.label, pytest.approx(iv.start_s), pytest.approx(iv.end_s)) for iv in true]
    assert info["labels"]["mixed"] == "mixed (3 aligned, 5 textgrid)"
    res = evaluate_reference(store, demo_corpus)
    assert res["by_source"]["textgrid"]["within_20ms"] == 1.0
    assert res["by_source"]["aligned"]["within_20ms"] >= 0.6, res


# ---- bad input: one clear message each, and the store exactly as it was ----

def _counts(store):
    from avdb.store.corpus_io import table_counts

    with store.connect() as conn:
        c = table_counts(conn)
    c.pop("imports")
    return c


def _broken(session_copy, demo_corpus, name, takes=("neutral", "s001_r1", "s001_r2")):
    folder = session_copy(takes, name=name)
    shutil.copy(demo_corpus / "takes.tsv", folder / "takes.tsv")
    _restrict_tsv(folder)
    for p in folder.glob("*.TextGrid"):
        p.unlink()
    return folder


def _set_text(folder, take, text):
    lines = (folder / "takes.tsv").read_text(encoding="utf-8").splitlines()
    out = []
    for ln in lines:
        cols = ln.split("\t")
        if cols[0] == take:
            cols[3] = text
        out.append("\t".join(cols))
    (folder / "takes.tsv").write_text("\n".join(out) + "\n", encoding="utf-8")


def test_every_unknown_word_is_listed_in_one_error_and_lexicon_txt_fixes_it(session_copy, demo_corpus, store):
    from avdb.align.selflabel import plan_alignment
    from avdb.corpus.session import load_session
    from avdb.importer import import_path

    folder = _broken(session_copy, demo_corpus, "oov")
    _set_text(folder, "s001_r1", "the zzxq went blorptastic")
    _set_text(folder, "s001_r2", "zzxq again")
    before = _counts(store)
    with pytest.raises(InputError) as exc:
        import_path(store, folder, align=True)
    msg = str(exc.value)
    assert "takes.tsv" in msg and "2 words are in neither the CMU dictionary nor lexicon.txt" in msg
    assert "'blorptastic' (take s001_r1)" in msg and "'zzxq' (takes s001_r1, s001_r2)" in msg
    assert str(folder / "lexicon.txt") in msg
    assert _counts(store) == before
    (folder / "lexicon.txt").write_text("# made-up words\nZZXQ Z IH1 K S\nblorptastic B L AO1 R P T AE1 S T IH0 K\n",
                                        encoding="utf-8")
    plan = plan_alignment(load_session(folder, require_labels=False))
    assert plan.transcripts["s001_r2"][1][0] == [["Z", "IH1", "K", "S"]]


def test_a_bad_lexicon_line_is_named(session_copy, demo_corpus, store):
    from avdb.importer import import_path

    folder = _broken(session_copy, demo_corpus, "badlex")
    (folder / "lexicon.txt").write_text("zzxq Z IH1 K S\nfoo F UW1 Q\n", encoding="utf-8")
    before = _counts(store)
    with pytest.raises(InputError, match=r"lexicon.txt \(line 2\): 'Q' is not an ARPAbet phone"):
        import_path(store, folder, align=True)
    assert _counts(store) == before


def test_a_take_without_text_or_textgrid_is_named(session_copy, demo_corpus, store):
    from avdb.importer import import_path

    folder = _broken(session_copy, demo_corpus, "notext")
    _set_text(folder, "s001_r2", "")
    before = _counts(store)
    with pytest.raises(InputError, match="1 take has neither a TextGrid nor text to align: s001_r2"):
        import_path(store, folder, align=True)
    assert _counts(store) == before
    with store.connect() as conn:
        status = conn.exec_driver_sql("SELECT status FROM imports ORDER BY id DESC LIMIT 1").scalar()
    assert status == "failed"


def test_an_empty_wav_is_named(session_copy, demo_corpus, store):
    from avdb.corpus.audio import write_wav
    from avdb.importer import import_path

    folder = _broken(session_copy, demo_corpus, "emptywav")
    write_wav(folder / "s001_r2.wav", np.zeros(0, np.float32))
    before = _counts(store)
    with pytest.raises(InputError, match=r"s001_r2.wav: audio file holds no samples"):
        import_path(store, folder, align=True)
    assert _counts(store) == before


def test_a_text_that_does_not_cover_the_speech_is_refused(session_copy, demo_corpus, store):
    from avdb.importer import import_path

    folder = _broken(session_copy, demo_corpus, "partial", takes=("neutral", "s001_r1", "s001_r2", "s001_r3",
                                                                 "s002_r1", "s002_r2", "s003_r1", "s004_r1"))
    text = next(ln.split("\t")[3] for ln in (folder / "takes.tsv").read_text().splitlines() if ln.startswith("s001_r2"))
    _set_text(folder, "s001_r2", " ".join(text.split()[:2]))
    before = _counts(store)
    with pytest.raises(InputError, match=r"s001_r2 \(the text leaves \d+% of the speech unexplained"):
        import_path(store, folder, align=True)
    assert _counts(store) == before


def test_without_align_a_missing_textgrid_says_to_pass_it(session_copy, demo_corpus, store):
    from avdb.importer import import_path

    folder = _broken(session_copy, demo_corpus, "noalign")
    with pytest.raises(InputError, match="pass --align"):
        import_path(store, folder)


def test_a_fully_labelled_session_imports_the_same_with_or_without_align(session_copy, store):
    from avdb.importer import import_path

    folder = session_copy(name="labelled")
    assert import_path(store, folder, align=True).status == "imported"
    assert import_path(store, folder).status == "unchanged"
    with store.connect() as conn:
        assert conn.exec_driver_sql("SELECT DISTINCT source FROM phones").fetchall() == [("textgrid",)]


def test_align_is_for_session_folders(tmp_path, store):
    from avdb.importer import import_path

    with pytest.raises(InputError, match="--align labels avdb session folders only, not mocha corpora"):
        import_path(store, tmp_path, fmt="mocha", align=True)


# ---- the maths ----

def test_forward_backward_equals_brute_force_over_all_paths():
    from avdb.align.flatstart import forward_backward

    rng = np.random.default_rng(3)
    T, S = 6, 3
    emit = np.log(rng.random((T, S)))
    loop, step = np.log(rng.uniform(0.2, 0.8, S)), None
    step = np.log1p(-np.exp(loop))
    paths, scores = [], []
    for p in itertools.product(range(S), repeat=T):
        if p[0] != 0 or p[-1] != S - 1 or any(b - a not in (0, 1) for a, b in zip(p, p[1:])):
            continue
        s = emit[0, 0] + sum((loop[a] if a == b else step[a]) + emit[t + 1, b] for t, (a, b) in enumerate(zip(p, p[1:])))
        paths.append(p)
        scores.append(s)
    scores = np.array(scores)
    log_p = np.logaddexp.reduce(scores)
    post = np.exp(scores - log_p)
    gamma_bf = np.zeros((T, S))
    for p, w in zip(paths, post):
        gamma_bf[np.arange(T), p] += w
    gamma, xl, xs, lp = forward_backward(emit, loop, step)
    assert lp == pytest.approx(log_p)
    np.testing.assert_allclose(gamma, gamma_bf, atol=1e-9)
    np.testing.assert_allclose(gamma.sum(1), 1.0)
    np.testing.assert_allclose(xl + xs, gamma.sum(0))   # every visit stays, moves on or (last state) ends


def test_em_statistics_sum_every_occurrence_of_a_repeated_phone():
    """The E step merges a phone's visits (phone 1, phone 0, phone 1 again) into its one model's
    statistics: equal to summing the posteriors of each visit on its own."""
    from avdb.align.flatstart import Accumulators, chain_posteriors, forward_backward_numpy
    from avdb.align.model import PhoneHMM, squares

    rng = np.random.default_rng(0)
    T, M, D, P = 50, 3, 4, 4
    hmm = PhoneHMM([f"p{i}" for i in range(P)], rng.dirichlet(np.ones(M), 3 * P), rng.normal(0, 1, (3 * P, M, D)),
                   rng.uniform(0.5, 2, (3 * P, M, D)), np.log(np.full((P, 3), 0.7)), np.log(np.full((P, 3), 0.3)),
                   np.zeros((P, P)), np.zeros(P), np.zeros(D), np.ones(D))
    g = np.array([3, 4, 5, 0, 1, 2, 3, 4, 5])
    x = rng.normal(0, 1, (T, D)).astype(np.float32)
    xx = squares(x)
    acc = Accumulators.zeros(3 * P, M, D)
    uniq, post, xl, xs, log_p = chain_posteriors(hmm, xx, g)
    acc.add(uniq, post, xx)
    comp = hmm.gaussians().scores(xx, g).astype(np.float64)             # [T, S, M], one column per visit
    emit = np.logaddexp.reduce(comp, axis=2)
    gamma, xl_ref, xs_ref, lp_ref = forward_backward_numpy(emit, hmm.loop.reshape(-1)[g], hmm.step.reshape(-1)[g])
    visit = gamma[..., None] * np.exp(comp - emit[..., None])
    occ, first, second = np.zeros((3 * P, M)), np.zeros((3 * P, M, D)), np.zeros((3 * P, M, D))
    for s, gs in enumerate(g):
        occ[gs] += visit[:, s].sum(0)
        first[gs] += visit[:, s].T @ x
        second[gs] += visit[:, s].T @ (x * x)
    assert log_p == pytest.approx(lp_ref, rel=1e-6)
    np.testing.assert_allclose(xl, xl_ref, rtol=1e-5)
    np.testing.assert_allclose(acc.occ, occ, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(acc.first, first, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(acc.second, second, rtol=1e-4, atol=1e-6)
    assert acc.occ.sum() == pytest.approx(T)                            # every frame is counted once


def test_a_phone_without_a_model_backs_off_to_its_class_or_names_the_word():
    from avdb.align.graphs import text_graph
    from avdb.align.model import PhoneHMM

    phones = ["ih", "sil", "t"]
    P = len(phones)
    hmm = PhoneHMM(phones, np.ones((3 * P, 1)), np.zeros((3 * P, 1, 2)), np.ones((3 * P, 1, 2)),
                   np.log(np.full((P, 3), 0.5)), np.log(np.full((P, 3), 0.5)), np.zeros((P, P)), np.zeros(P),
                   np.zeros(2), np.ones(2))
    tg = text_graph(hmm, [[["eh", "t"]]], words=["et"])
    assert tg.labels.count("eh") == 1 and tg.models[tg.labels.index("eh")] == "ih" and tg.backoff == {"eh": "ih"}
    with pytest.raises(AvdbError, match="phone 'zh' in word 'beige' of take x1 has no model, nor does any phone "
                                        r"of its class \(postalveolar\)"):
        text_graph(hmm, [[["t"]], [["eh", "zh"]]], words=["t", "beige"], where="take x1")


def test_cli_import_align_export_and_reference_scores(session_copy, demo_corpus, tmp_path):
    folder = _broken(session_copy, demo_corpus, "cli")
    db = tmp_path / "cli.duckdb"

    def run(*args):
        r = run_avdb(*args, "--db", db)
        assert r.returncode == 0, r.stderr
        return r.stdout

    assert "labelled 3 takes with avdb's own aligner" in run("import", folder, "--align")
    assert "labels: aligned" in run("info")
    assert "wrote 3 TextGrids of session 'cli'" in run("export-labels", "-o", tmp_path / "out")
    assert (tmp_path / "out" / "cli" / "s001_r1.TextGrid").exists()
    out = run("evaluate", "--labels", "--reference", demo_corpus)
    assert "3 takes against" in out and "within 20 ms" in out and "mean error" in out
    assert "per phone class" in out and "    bilabial" in out and "starts" in out
