"""Batch synthesis: folders and manifests, failures by name, local workers and Dask give the same values."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from avdb.errors import InputError
from avdb.formats.fap import read_fap
from avdb.select.methods import AVDB, PAPER
from avdb.synthesis.batch import gather_inputs, synth_batch
from avdb.synthesis.synthesizer import synth_file


@pytest.fixture
def inputs(tmp_path, demo_corpus):
    """A folder: three labelled recordings, one with another recording's labels, one that is not audio."""
    d = tmp_path / "in"
    d.mkdir()
    for t in ("t001_r1", "t002_r1", "s001_r3"):
        shutil.copy(demo_corpus / f"{t}.wav", d)
        shutil.copy(demo_corpus / f"{t}.TextGrid", d)
    shutil.copy(demo_corpus / "s002_r3.wav", d / "mislabelled.wav")
    shutil.copy(demo_corpus / "t002_r1.TextGrid", d / "mislabelled.TextGrid")
    (d / "broken.wav").write_bytes(b"RIFF not really")
    return d


def test_a_folder_is_synthesized_and_bad_inputs_are_named(built_store, inputs, tmp_path):
    store, _ = built_store
    r = synth_batch(store, inputs, tmp_path / "out", cfg=PAPER, formats="fap,csv", keep_frames=True)
    assert [i.name for i in r.items] == ["broken", "mislabelled", "s001_r3", "t001_r1", "t002_r1"]
    failed = {f.name: f.error for f in r.failed}
    assert set(failed) == {"broken", "mislabelled"}
    assert "broken.wav" in failed["broken"] and "not a readable audio file" in failed["broken"]
    assert "mislabelled.TextGrid" in failed["mislabelled"] and "but the audio lasts" in failed["mislabelled"]
    for it in r.items:
        if it.error:
            assert not list((tmp_path / "out").glob(f"{it.name}.*"))
            continue
        assert sorted(p.rsplit(".", 1)[1] for p in it.outputs) == ["csv", "fap"]
        fap = read_fap(tmp_path / "out" / f"{it.name}.fap")
        assert len(fap.frames) == it.frames == len(it.fap)
    # each output is what synthesizing that file alone gives (to float rounding)
    alone = synth_file(store, inputs / "t001_r1.wav", inputs / "t001_r1.TextGrid", cfg=PAPER)
    got = next(i for i in r.items if i.name == "t001_r1")
    np.testing.assert_allclose(got.fap, alone.selection.frames, rtol=1e-6, atol=1e-6)


def test_a_folder_of_flac_and_m4a_recordings_is_a_batch(built_store, demo_corpus, tmp_path):
    """A folder batch took .wav files only; a video in the folder (maybe an export) is not an input."""
    import soundfile as sf

    from avdb.corpus.audio import read_wav
    from tests.media import encode

    store, _ = built_store
    d = tmp_path / "in"
    d.mkdir()
    for t, suffix in (("t001_r1", ".flac"), ("t002_r1", ".m4a")):
        wav = read_wav(demo_corpus / f"{t}.wav")
        if suffix == ".flac":
            sf.write(d / f"{t}.flac", wav.samples, wav.rate)
        else:
            encode(d / f"{t}.m4a", wav.samples, wav.rate)
        shutil.copy(demo_corpus / f"{t}.TextGrid", d)
    encode(d / "export.mp4", np.zeros(16000, np.float32), 16000, video=True)
    r = synth_batch(store, d, tmp_path / "out", cfg=PAPER, formats="fap", keep_frames=True)
    assert [i.name for i in r.items] == ["t001_r1", "t002_r1"] and not r.failed
    alone = synth_file(store, demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid", cfg=PAPER)
    np.testing.assert_allclose(r.items[0].fap, alone.selection.frames, rtol=1e-6, atol=1e-6)   # FLAC is lossless
    assert (tmp_path / "out" / "t002_r1.fap").exists()


def test_a_manifest_names_labels_and_outputs(built_store, demo_corpus, tmp_path):
    store, _ = built_store
    m = tmp_path / "list.tsv"
    m.write_text("audio\tlabels\tout\n"
                 f"{demo_corpus / 't001_r1.wav'}\t{demo_corpus / 't001_r1.TextGrid'}\tfirst\n"
                 f"{demo_corpus / 't002_r1.wav'}\t{demo_corpus / 't002_r1.TextGrid'}\tsub/second.json\n",
                 encoding="utf-8")
    r = synth_batch(store, m, tmp_path / "out", cfg=PAPER, formats=["fap", ".csv"])
    assert not r.failed
    assert (tmp_path / "out" / "first.fap").exists() and (tmp_path / "out" / "first.csv").exists()
    # each input says how it was labelled, as one-file synth does (a batch's .json had no labelling)
    second = json.loads((tmp_path / "out" / "sub" / "second.json").read_text())
    assert second["labelling"] == {"front_end": "file", "mode": "labels", "reason": str(demo_corpus / "t002_r1.TextGrid"),
                                   "confidence": None, "recognized": None}
    assert r.to_json()["labelled_by"] == {"first": "labels", "second": "labels"}
    assert "labels: 2 from TextGrids" in r.to_text().splitlines()


def test_bad_manifests_say_where(tmp_path):
    m = tmp_path / "bad.tsv"
    m.write_text("audio\tvoice\nx.wav\tbob\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"bad.tsv \(line 1\): unknown column\(s\) voice"):
        gather_inputs(m)
    m.write_text("audio\tlabels\n\tx.TextGrid\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"bad.tsv \(line 2\): the audio field is empty"):
        gather_inputs(m)
    with pytest.raises(InputError, match="does not exist"):
        gather_inputs(tmp_path / "nothere")


def test_a_manifest_saved_with_a_bom_reads_its_header(tmp_path):
    """Excel and Notepad save UTF-8 with a byte-order mark: the header was then 'not an audio column'."""
    m = tmp_path / "excel.tsv"
    m.write_bytes("\ufeffaudio\ttext\tout\r\nx.wav\tfire fox\tff.csv\r\n".encode("utf-8"))
    (item,) = gather_inputs(m)
    assert item.audio == tmp_path / "x.wav" and item.text == "fire fox" and item.name == "ff"


def test_no_output_is_written_onto_an_input_of_the_batch(built_store, demo_corpus, tmp_path):
    """A manifest's out column could name its own recording, or another row's (the later output was
    then made from the overwritten file): exit 0, inputs destroyed. Refused before any work now."""
    store, _ = built_store
    d = tmp_path / "in"
    d.mkdir()
    for t in ("t001_r1", "t002_r1"):
        shutil.copy(demo_corpus / f"{t}.wav", d)
        shutil.copy(demo_corpus / f"{t}.TextGrid", d)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    cases = {
        "own": ("t001_r1.wav\tt001_r1.TextGrid\tt001_r1.wav\n", "is its own recording"),
        "other": ("t001_r1.wav\tt001_r1.TextGrid\tt002_r1.TextGrid\n"
                  "t002_r1.wav\tt002_r1.TextGrid\tsecond.fap\n", "is the TextGrid of "),
    }
    for name, (rows, says) in cases.items():
        m = d / f"{name}.tsv"
        m.write_text("audio\tlabels\tout\n" + rows, encoding="utf-8")
        with pytest.raises(InputError) as err:
            synth_batch(store, m, d, cfg=PAPER)
        assert says in str(err.value) and "writing it would destroy it" in str(err.value), str(err.value)
        assert str(err.value).startswith(f"{m} line 2")
    assert {p.name: p.read_bytes() for p in d.iterdir() if p.suffix != ".tsv"} == before
    assert not list(d.glob("*.fap"))


def test_an_empty_transcript_beside_a_recording_is_named(built_store, demo_corpus, tmp_path):
    """The error named the WAV and said "the text holds no words", never the .txt that was empty."""
    store, _ = built_store
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(demo_corpus / "t001_r1.wav", d / "a.wav")
    (d / "a.txt").write_text("  \n")
    r = synth_batch(store, d, tmp_path / "out", cfg=PAPER)
    assert [f.error for f in r.failed] == [f"{d / 'a.txt'}: the transcript holds no words — write the words said, "
                                           "or remove it to have the speech recognized"]
    assert r.to_text().splitlines()[0] == "synthesized none of 1 input"


def test_a_folder_batch_whose_recordings_share_a_name_says_how_to_part_them(built_store, demo_corpus, tmp_path):
    import soundfile as sf

    from avdb.corpus.audio import read_wav

    store, _ = built_store
    d = tmp_path / "in"
    d.mkdir()
    wav = read_wav(demo_corpus / "t001_r1.wav")
    sf.write(d / "v.flac", wav.samples, wav.rate)
    sf.write(d / "v.wav", wav.samples, wav.rate)
    with pytest.raises(InputError) as err:
        synth_batch(store, d, tmp_path / "out", cfg=PAPER)
    assert "writes the same file" in str(err.value) and "rename one of the recordings (they share a name)" in str(err.value)


def _labelled(inputs):
    return [p for p in sorted(inputs.glob("*.wav")) if p.with_suffix(".TextGrid").exists() and p.stem != "mislabelled"]


def test_local_workers_give_the_same_values_bit_for_bit(built_store, inputs, tmp_path):
    store, _ = built_store
    files = _labelled(inputs)
    one = synth_batch(store, files, tmp_path / "a", cfg=AVDB, keep_frames=True, chunk=2)
    two = synth_batch(store, files, tmp_path / "b", cfg=AVDB, keep_frames=True, chunk=2, workers=2)
    assert two.engine == "2 local workers" and not two.failed
    for a, b in zip(one.items, two.items):
        assert a.name == b.name
        np.testing.assert_array_equal(a.fap, b.fap)
    assert (tmp_path / "a" / "t001_r1.fap").read_bytes() == (tmp_path / "b" / "t001_r1.fap").read_bytes()


def test_a_dask_local_cluster_gives_the_same_values_bit_for_bit(built_store, inputs, tmp_path):
    pytest.importorskip("distributed", reason="Dask is an optional extra: pip install 'avdb[dask]'")
    store, _ = built_store
    files = _labelled(inputs)
    one = synth_batch(store, files, tmp_path / "a", cfg=AVDB, keep_frames=True, chunk=2)
    dsk = synth_batch(store, files, tmp_path / "d", cfg=AVDB, keep_frames=True, chunk=2, dask="local", workers=2)
    assert dsk.engine.startswith("dask local (2 workers") and not dsk.failed
    for a, b in zip(one.items, dsk.items):
        np.testing.assert_array_equal(a.fap, b.fap)


def test_the_command_writes_a_folder_and_names_what_failed(built_store, inputs, tmp_path):
    from tests.cli_runner import run_avdb

    store, _ = built_store
    r = run_avdb("synth", str(inputs), "-o", str(tmp_path / "cli"), "--format", "fap,json", "--method", "paper",
                 "--db", str(store.path), "--json")
    assert r.returncode == 1
    doc = json.loads(r.stdout)
    assert doc["inputs"] == 5 and doc["written"] == 3 and set(doc["failed"]) == {"broken", "mislabelled"}
    assert sorted(p.name for p in (tmp_path / "cli").iterdir()) == sorted(
        f"{n}.{s}" for n in ("s001_r3", "t001_r1", "t002_r1") for s in ("fap", "json"))
    assert "2 of 5 inputs failed" in r.stderr
    bad = run_avdb("synth", str(inputs), "-o", str(tmp_path / "x"), "--format", "fap,doc", "--db", str(store.path))
    assert bad.returncode == 1 and "doc" in bad.stderr and not (tmp_path / "x").exists()
