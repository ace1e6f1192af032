"""Speaker detection for ``--aligner auto``: the store's speakers are recognised, any other voice is not."""

from __future__ import annotations

import io

import numpy as np
import pytest

from avdb.align.speaker import SpeakerModel, fit_speakers, identify
from avdb.corpus.demo import DemoConfig, generate_corpus
from avdb.errors import AvdbError
from tests.conftest import REAL

VOICES = REAL.parent / "voices"


def mfccs(samples_list) -> list[np.ndarray]:
    from avdb.featurize.mfcc import take_mfcc

    return [take_mfcc(np.asarray(x, np.float32))[1] for x in samples_list]


def takes_of(folder) -> list[np.ndarray]:
    from avdb.corpus.audio import read_wav

    return mfccs(read_wav(w).samples for w in sorted(folder.glob("*.wav")) if w.stem != "neutral")


@pytest.fixture(scope="module")
def demo(demo_corpus):
    return fit_speakers({"demo": takes_of(demo_corpus)})


@pytest.fixture(scope="module")
def unseen_demo_takes(tmp_path_factory):
    """Takes of the demo talker that no store holds: another seed, other sentences."""
    return takes_of(generate_corpus(tmp_path_factory.mktemp("unseen"), DemoConfig(sentences=3, reps=1,
                                                                                   test_sentences=1, seed=41)))


def test_the_stores_speaker_is_recognised_on_takes_it_does_not_hold(demo, unseen_demo_takes):
    got = [identify(demo, x) for x in unseen_demo_takes]
    assert all(g.speaker == "demo" for g in got), [g.reason for g in got]
    assert all(g.score >= g.threshold and "matches the store's speaker 'demo'" in g.reason for g in got)


def deeper(x: np.ndarray) -> np.ndarray:
    """Another voice: the recording slowed to 0.8× (pitch and formants 20 % lower), as a longer
    vocal tract would speak it."""
    from avdb.corpus.audio import resample

    return resample(np.asarray(x, np.float32), 16000, 20000)


def test_noise_and_another_voice_are_not_the_stores_speaker(demo, demo_corpus):
    from avdb.corpus.audio import read_wav

    rng = np.random.default_rng(0)
    noise = identify(demo, mfccs([0.1 * rng.normal(size=32000)])[0])
    other = identify(demo, mfccs([deeper(read_wav(next(demo_corpus.glob("t001*.wav"))).samples)])[0])
    for g in (noise, other):
        assert g.speaker is None and g.candidate == "demo"
        assert "none of the store's speakers" in g.reason


@pytest.mark.skipif(not VOICES.exists() or not (REAL / "hprc").exists(), reason="../shared/data is not present")
def test_real_foreign_voices_go_to_the_generic_front_end(demo):
    from avdb.corpus.adapters.hprc import hprc_audio
    from avdb.corpus.audio import read_wav, resample

    xs = [read_wav(w).samples for w in sorted(VOICES.glob("*.wav"))]
    for mat in sorted(REAL.glob("hprc*/*.mat")):
        y, sr = hprc_audio(mat)
        xs.append(resample(y.astype(np.float32), sr, 16000))
    got = [identify(demo, m) for m in mfccs(xs)]
    assert len(got) >= 9 and all(g.speaker is None for g in got), [g.reason for g in got]


def test_two_speakers_are_told_apart(demo_corpus):
    """A second voice (the demo talker, deeper) in the same store: each unseen take goes to its own."""
    from avdb.corpus.audio import read_wav

    def low(xs):
        return [deeper(x) for x in xs]

    wavs = [read_wav(w).samples for w in sorted(demo_corpus.glob("s*.wav"))]
    model = fit_speakers({"demo": mfccs(wavs), "low": mfccs(low(wavs))})
    assert model.speakers == ("demo", "low")
    probe = [read_wav(w).samples for w in sorted(demo_corpus.glob("t*.wav"))]
    assert [identify(model, m).speaker for m in mfccs(probe)] == ["demo"] * len(probe)
    assert [identify(model, m).speaker for m in mfccs(low(probe))] == ["low"] * len(probe)


def test_the_model_is_plain_arrays_and_round_trips(demo, unseen_demo_takes):
    arrays = demo.to_arrays()
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as z:                       # no pickle anywhere
        back = SpeakerModel.from_arrays(dict(z))
    assert back.speakers == demo.speakers
    x = unseen_demo_takes[0]
    assert identify(back, x) == identify(demo, x)
    with pytest.raises(AvdbError, match="lacks thresholds"):
        SpeakerModel.from_arrays({k: v for k, v in arrays.items() if k != "thresholds"})


def test_bad_input_is_one_clear_error(demo):
    with pytest.raises(AvdbError, match=r"mfcc.shape=\(5, 3\) must be \(n_frames, 16\)"):
        identify(demo, np.zeros((5, 3)))
    with pytest.raises(AvdbError, match="no speaker to model"):
        fit_speakers({})
