"""The corpus-trained aligner: decoder vs brute force, forced alignment, OOV words, CLI round trip."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from avdb.align.decode import NEG_INF, Graph, path_score, viterbi_graph
from avdb.errors import AvdbError
from tests.cli_runner import run_avdb


@pytest.mark.parametrize("N, T", [(2, 7), (5, 4)])      # sparse and dense arc paths of the decoder
def test_decoder_equals_brute_force_on_a_tiny_hmm(N, T):
    rng = np.random.default_rng(N * 10 + T)
    g = Graph(arcs=np.log(rng.random((N, N))), start=np.log(rng.random(N)), final=np.log(rng.random(N)),
              loop=np.log(rng.uniform(0.2, 0.8, (N, 3))), step=np.log(rng.uniform(0.2, 0.8, (N, 3))))
    emit = np.log(rng.random((T, N, 3)))
    best = NEG_INF
    for nodes in itertools.product(range(N), repeat=T):
        for states in itertools.product(range(3), repeat=T):
            best = max(best, path_score(emit, g, list(nodes), list(states)))
    a = viterbi_graph(emit, g)
    assert a.score == pytest.approx(best)
    nodes = np.repeat(a.nodes, a.end - a.start)
    assert path_score(emit, g, list(nodes), list(a.states)) == pytest.approx(best)


@pytest.fixture(scope="module")
def aligner_store(built_store, tmp_path_factory):
    """A copy of the built store with an aligner trained (the shared one stays without: other
    tests in this worker need a store that has none)."""
    from avdb.align.service import train_aligner
    from tests.conftest import own_copy

    store = own_copy(built_store[0], tmp_path_factory.mktemp("aligner"))
    seen = []
    train_aligner(store, progress=lambda stage, done, total: seen.append((stage, done, total)))
    # a long step shows what it is doing: every round's state fits, counting up to their total
    rounds = {stage for stage, _, _ in seen}
    assert rounds == {f"aligner round {k} of 3: fitting states" for k in (1, 2, 3)}
    assert all(0 <= done < total for _, done, total in seen)
    return store


def test_forced_alignment_recovers_the_boundaries(aligner_store, demo_corpus):
    from avdb.align.service import align_audio
    from avdb.corpus.labels import read_textgrid
    from avdb.evaluate.labels import boundary_errors

    text = next(ln.split("\t")[3] for ln in (demo_corpus / "takes.tsv").read_text().splitlines()
                if ln.startswith("s002_r3\t"))
    phones, words, mode = align_audio(aligner_store, demo_corpus / "s002_r3.wav", text=text)
    assert mode == "aligned" and [w.label for w in words if w.label] == text.split()
    true = [(iv.label.lower().rstrip("012"), iv.start_s, iv.end_s)
            for iv in read_textgrid(demo_corpus / "s002_r3.TextGrid").tier("phones")]
    err = boundary_errors(phones, true)
    assert np.isfinite(err).all()
    assert np.mean(err <= 0.05) >= 0.9


def test_a_text_that_does_not_cover_the_speech_gets_a_warning(aligner_store, demo_corpus):
    """Issue 13 point 6: `--text` with 2 of 7 words used to align without a word of warning."""
    from avdb.align.service import align_audio

    text = next(ln.split("\t")[3] for ln in (demo_corpus / "takes.tsv").read_text().splitlines()
                if ln.startswith("t001_r1\t"))
    full = align_audio(aligner_store, demo_corpus / "t001_r1.wav", text=text)
    part = align_audio(aligner_store, demo_corpus / "t001_r1.wav", text=" ".join(text.split()[:2]))
    assert full.warnings == ()
    assert len(part.warnings) == 1 and "of the speech unexplained" in part.warnings[0]
    assert "is the text complete?" in part.warnings[0]


def test_out_of_vocabulary_words_are_named(aligner_store, demo_corpus):
    from avdb.align.service import align_audio

    with pytest.raises(AvdbError, match="not in the corpus or the CMU dictionary: blorptastic, zzxq") as err:
        align_audio(aligner_store, demo_corpus / "t001_r1.wav", text="the zzxq blorptastic")
    assert "--lexicon FILE" in str(err.value)     # what both `align` and `synth` take (`align` has no --labels)


def test_the_corpus_aligner_takes_the_users_lexicon(aligner_store, demo_corpus, tmp_path):
    """`--lexicon` was read, then ignored by the corpus front end: its words stayed "not in the
    dictionary". Its pronunciation comes first, before the corpus's and CMUdict's."""
    from avdb.corpus.audio import read_wav
    from avdb.synthesis.labelling import front_ends

    lex = tmp_path / "lexicon.txt"
    lex.write_text("zzxq Z IH1 K S\nblorptastic B L AO1 R P T AE1 S T IH0 K\nthe DH IY1\n")
    fe = front_ends(aligner_store, choice="corpus", lexicon=lex, force=True)   # the words are not what t001 says
    lab = fe.label(read_wav(demo_corpus / "t001_r1.wav"), text="the zzxq blorptastic", where="t001_r1.wav")
    assert [w.label for w in lab.words if w.label] == ["the", "zzxq", "blorptastic"]
    spoken = [p.label.rstrip("012").upper() for p in lab.phones if p.label not in ("sil", "sp", "")]
    assert spoken == ["DH", "IY", "Z", "IH", "K", "S", "B", "L", "AO", "R", "P", "T", "AE", "S", "T", "IH", "K"]


def test_align_writes_a_textgrid_the_reader_takes_and_synth_needs_no_labels(aligner_store, demo_corpus, tmp_path):
    from avdb.corpus.labels import read_textgrid, validate_tier

    db = aligner_store.path
    aligner_store.close()                 # let the CLI process take the store's lock
    out = tmp_path / "t.TextGrid"
    r = run_avdb("align", demo_corpus / "t001_r1.wav", "-o", out, "--db", db)
    assert r.returncode == 0, r.stderr
    tier = read_textgrid(out).tier("phones")
    validate_tier(str(out), "phones", tier)
    assert len(tier) > 5
    fap = tmp_path / "t.fap"
    r = run_avdb("synth", demo_corpus / "t001_r1.wav", "-o", fap, "--db", db)
    assert r.returncode == 0, r.stderr
    assert "recognized the speech with the corpus front end" in r.stdout and fap.exists()
    aligner_store.close()


@pytest.mark.skipif(not __import__("tests.conftest", fromlist=["REAL"]).REAL.exists(),
                    reason="../shared/data/real is not present")
def test_real_speech_end_to_end_with_a_tiny_corpus(tmp_path):
    """HPRC + MOCHA + XRMB samples (three utterances) train an aligner that aligns real speech."""
    from avdb.align.service import align_audio, train_aligner
    from avdb.corpus.adapters.hprc import hprc_audio, read_hprc
    from avdb.corpus.audio import write_wav
    from avdb.evaluate.labels import boundary_errors
    from avdb.importer import import_path
    from avdb.store import init_store
    from tests.conftest import REAL

    store = init_store(tmp_path / "real.duckdb")
    for fmt in ("hprc", "mocha", "xrmb"):
        import_path(store, REAL / fmt)
    with store.begin() as conn:
        conn.exec_driver_sql("UPDATE takes SET split = 'train'")
    train_aligner(store)
    mat = REAL / "hprc" / "M01_B01_S01_R01_N.mat"
    y, sr = hprc_audio(mat)
    write_wav(tmp_path / "m01.wav", y / np.abs(y).max() * 0.9, sr)
    phones, _, mode = align_audio(store, tmp_path / "m01.wav", text="The birch canoe slid on the smooth planks.")
    audio = read_hprc(mat)["AUDIO"]
    true = [(str(p.LABEL).lower().rstrip("012").replace("sp", "sil"), float(p.OFFS[0]), float(p.OFFS[1]))
            for p in audio.PHONES]
    err = boundary_errors(phones, true)
    assert mode == "aligned" and np.isfinite(err).all() and np.mean(err <= 0.05) >= 0.8
