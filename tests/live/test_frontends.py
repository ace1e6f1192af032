"""The incremental front ends: the frame-synchronous decoder against the offline one, the streamed
aligner features against the offline ones, and what each front end hears in a stream."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from avdb.align.decode import Graph, viterbi_graph
from avdb.align.model import features as offline_features
from avdb.live.corpus_frontend import OnlineGraphViterbi, features
from avdb.live.frontend import LabelFrontEnd
from avdb.retarget.arkit import ARKIT_NAMES

VOICES = next((p / "shared" / "data" / "voices" for p in Path(__file__).resolve().parents
               if (p / "shared" / "data" / "voices").is_dir()), Path("shared/data/voices"))


@pytest.mark.parametrize("seed", range(3))
def test_the_decoder_fed_frame_by_frame_ends_on_the_offline_path(seed):
    rng = np.random.default_rng(seed)
    N, T = 6, 60
    g = Graph(arcs=np.log(rng.random((N, N))), start=np.log(rng.random(N)), final=np.zeros(N),
              loop=np.log(rng.uniform(0.3, 0.9, (N, 3))), step=np.log(rng.uniform(0.1, 0.7, (N, 3))))
    emit = 3 * np.log(rng.random((T, N, 3)))
    ref = viterbi_graph(emit, g)
    dec = OnlineGraphViterbi(g)
    for e in emit:
        dec.step(e)
    nodes, start, end = dec.trace(final=True)
    np.testing.assert_array_equal(nodes, ref.nodes)
    np.testing.assert_array_equal(start, ref.start)
    np.testing.assert_array_equal(end, ref.end)
    # a trace from a later frame is the same path's tail; releasing older frames keeps it
    dec.release(20)
    tail = dec.trace(25, final=True)
    assert tail[1][0] == 25 and tail[2][-1] == T and list(tail[0]) == list(ref.nodes[ref.end > 25])


def test_a_look_ahead_trace_leaves_the_decoder_as_it_was():
    rng = np.random.default_rng(9)
    N = 4
    g = Graph(arcs=np.log(rng.random((N, N))), start=np.zeros(N), final=np.zeros(N),
              loop=np.log(np.full((N, 3), 0.6)), step=np.log(np.full((N, 3), 0.4)))
    emit = np.log(rng.random((30, N, 3)))
    a, b = OnlineGraphViterbi(g), OnlineGraphViterbi(g)
    for e in emit[:20]:
        a.step(e)
        b.step(e)
    nodes, _, end = a.trace_ahead(emit[20:24])
    assert end[-1] == 24
    for e in emit[20:]:
        a.step(e)
        b.step(e)
    assert [list(x) for x in a.trace(final=True)] == [list(x) for x in b.trace(final=True)]


def test_streamed_aligner_features_are_the_offline_ones():
    rng = np.random.default_rng(1)
    cms = rng.normal(size=(40, 16)).astype(np.float32)
    np.testing.assert_allclose(features(cms), offline_features(cms), atol=1e-5)
    # a chunk with 4 frames of context each side gives the interior frames exactly
    np.testing.assert_allclose(features(cms[6:30])[4:-4], offline_features(cms)[10:26], atol=1e-5)


def test_known_labels_are_revealed_as_the_audio_reaches_them():
    class Clock:
        audio_s = 0.25

    fe = LabelFrontEnd([("sil", 0.0, 0.2), ("m", 0.2, 0.3), ("aa", 0.3, 0.5)])
    fe.accept(np.zeros(10), Clock)
    assert fe.segments(0.0) == [("sil", 0.0, 0.2), ("m", 0.2, 0.25)]
    assert fe.segments(0.21) == [("m", 0.2, 0.25)]
    Clock.audio_s = 0.5
    fe.finish(Clock)
    assert fe.segments(0.3) == [("aa", 0.3, 0.5)]


def test_the_corpus_front_end_hears_the_phones_of_a_corpus_voice(live_model, test_take):
    from avdb.corpus.audio import read_wav
    from avdb.evaluate.labels import edit_distance

    wav, labels = test_take
    x = read_wav(wav).samples
    engine = live_model.stream(aligner="corpus")
    heard = []
    for a in range(0, len(x), 320):
        engine.feed(x[a:a + 320])
        heard.append(engine.front.frontier_s)
    engine.finish()
    # the hypothesis keeps up with the audio: its frontier at most 30 ms behind each chunk's end
    ends = np.minimum(np.arange(320, len(x) + 320, 320), len(x)) / 16000
    assert np.all(np.asarray(heard)[10:] >= ends[10:] - 0.03)
    truth = [p.lower().rstrip("012") for p, _, _ in labels if p.lower() != "sil"]
    got = [p for p in engine.phones if p != "sil"]
    assert edit_distance(truth, got) / len(truth) < 0.35


def test_the_generic_front_end_streams_a_voice_the_store_never_heard(live_model):
    wav = VOICES / "mfa_michael.wav"
    if not wav.exists():
        pytest.skip("../shared/data/voices is not present")
    pytest.importorskip("pocketsphinx")
    from avdb.corpus.audio import read_wav

    x = read_wav(wav).samples
    engine = live_model.stream(aligner="generic")
    frames = [engine.feed(x[a:a + 320]) for a in range(0, len(x), 320)] + [engine.finish()]
    engine.close()
    phones = [p for p in engine.phones if p != "sil"]
    assert engine.front.name == "generic" and len(phones) >= 8          # "Michael is about to…": many phones
    jaw = np.concatenate([f.weights[:, ARKIT_NAMES.index("JawOpen")] for f in frames])
    assert sum(len(f) for f in frames) == int(np.floor(len(x) / 16000 * 60)) + 1
    assert jaw.max() - jaw.min() > 0.2                                    # the jaw moves with the speech


def test_auto_hears_with_both_until_the_speaker_model_decides(live_model, test_take):
    from avdb.corpus.audio import read_wav

    cases = [(test_take[0], "corpus")]
    if (VOICES / "mfa_michael.wav").exists():
        cases.append((VOICES / "mfa_michael.wav", "generic"))
    for wav, expected in cases:
        x = read_wav(wav).samples
        engine = live_model.stream(aligner="auto")
        for a in range(0, len(x), 320):
            engine.feed(x[a:a + 320])
            if a / 16000 < 0.9:
                assert not engine.front.decided
        engine.finish()
        engine.close()
        assert engine.front.decided and engine.front.name == expected, engine.front.reason
        assert "auto: the voice" in engine.front.reason and "first 1.0 s" in engine.front.reason


def test_a_long_generic_stream_is_cut_into_utterances_and_keeps_up(live_model):
    """pocketsphinx's hypothesis covers its utterance: a stream of 25 s is heard as several, so its
    cost per update does not grow with the stream's length."""
    wav = VOICES / "61-70968-0000.wav"
    if not wav.exists():
        pytest.skip("../shared/data/voices is not present")
    from avdb.corpus.audio import read_wav

    x = np.tile(read_wav(wav).samples, 5)                       # ~25 s of speech
    engine = live_model.stream(aligner="generic")
    bases, n = set(), 0
    for a in range(0, len(x), 320):
        n += len(engine.feed(x[a:a + 320]))
        bases.add(engine.front.base)
    n += len(engine.finish())
    engine.close()
    assert len(bases) >= 2 and n == int(np.floor(len(x) / 16000 * 60)) + 1
    assert len([p for p in engine.phones if p != "sil"]) > 100


def test_auto_does_not_decode_the_front_end_it_drops(live_model, test_take, monkeypatch):
    """At the decision the front end not chosen stops as it is: decoding it to the end (its result
    never used) cost a real voice's first stream 40 ms in one update, and 11 dropped frames."""
    from avdb.corpus.audio import read_wav
    from avdb.live.corpus_frontend import CorpusFrontEnd

    wav = VOICES / "mfa_michael.wav"
    if not wav.exists():
        pytest.skip("../shared/data/voices is not present")
    finished = []
    real_finish = CorpusFrontEnd.finish
    monkeypatch.setattr(CorpusFrontEnd, "finish", lambda self, mfcc: (finished.append(self), real_finish(self, mfcc)))
    x = read_wav(wav).samples
    engine = live_model.stream(aligner="auto")
    n = sum(len(engine.feed(x[a:a + 320])) for a in range(0, len(x), 320)) + len(engine.finish())
    engine.close()
    assert engine.front.name == "generic" and n == int(np.floor(len(x) / 16000 * 60)) + 1
    assert finished == []                       # the corpus front end was dropped, not decoded to the end
