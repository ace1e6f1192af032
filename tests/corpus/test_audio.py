"""Reading recordings that are not WAV: an .m4a (AAC) and a video's sound track are decoded with
PyAV; a video without sound and a broken file are one clear message."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.corpus.audio import read_wav
from avdb.errors import InputError
from tests.media import encode


@pytest.mark.parametrize("name, video", [("voice.m4a", False), ("interview.mp4", True)])
def test_an_m4a_or_a_videos_sound_reads_as_the_wav_it_was_made_from(demo_corpus, tmp_path, name, video):
    wav = read_wav(demo_corpus / "t001_r1.wav")
    encode(tmp_path / name, wav.samples, wav.rate, video=video)
    got = read_wav(tmp_path / name)
    assert got.source_rate == 16000
    # the encoder's priming (1024 samples) and the padding of its last frame (up to 1024) are trimmed,
    # to the container's time base (a video's is coarser than a sample)
    assert abs(len(got.samples) - len(wav.samples)) <= 16
    n = min(len(got.samples), len(wav.samples))
    assert np.corrcoef(got.samples[:n], wav.samples[:n])[0, 1] > 0.98      # in time, sample for sample


def test_a_video_without_sound_and_a_broken_m4a_are_one_line(demo_corpus, tmp_path):
    wav = read_wav(demo_corpus / "t001_r1.wav")
    encode(tmp_path / "silent.mp4", wav.samples, wav.rate, video=True, audio=False)
    with pytest.raises(InputError) as err:
        read_wav(tmp_path / "silent.mp4")
    assert str(err.value) == f"{tmp_path / 'silent.mp4'}: a video without a sound track — give a recording of the voice"
    # raw bytes and text FFmpeg opens as pictures are not called videos: libsndfile's own message stands
    for name, data in (("x.raw", np.random.default_rng(0).bytes(40_000)), ("notes.txt", b"hello\n" * 500)):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(InputError, match="not a readable audio file"):
            read_wav(tmp_path / name)
    encode(tmp_path / "ok.m4a", wav.samples, wav.rate)
    data = (tmp_path / "ok.m4a").read_bytes()
    for cut, what in ((data[:len(data) // 3], "cut"), (data[:64] + bytes(len(data) - 64), "zeroed")):
        (tmp_path / f"{what}.m4a").write_bytes(cut)
        with pytest.raises(InputError) as err:
            read_wav(tmp_path / f"{what}.m4a")
        assert str(err.value).startswith(f"{tmp_path / what}.m4a: ") and "\n" not in str(err.value)


def test_synth_of_an_m4a_writes_a_video_with_its_sound(built_store, demo_corpus, tmp_path):
    """The .mp4 export reads the input's sound too (it read WAV-family files only)."""
    import av

    from tests.cli_runner import run_avdb

    store, _ = built_store
    wav = read_wav(demo_corpus / "t001_r1.wav")
    encode(tmp_path / "t.m4a", wav.samples, wav.rate)
    db = store.path
    store.close()
    r = run_avdb("synth", tmp_path / "t.m4a", "--labels", demo_corpus / "t001_r1.TextGrid", "-o", tmp_path / "t.mp4",
                 "--db", db)
    assert r.returncode == 0, r.stderr
    with av.open(str(tmp_path / "t.mp4")) as c:
        samples = sum(f.samples for f in c.decode(audio=0))
        rate = c.streams.audio[0].rate
    assert samples / rate == pytest.approx(wav.duration_s, abs=0.05)
