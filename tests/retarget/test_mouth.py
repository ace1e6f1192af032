"""Rhubarb mouth cues and Oculus visemes: contiguous cues over the whole recording, closed lips on
bilabials and open mouths on open vowels, Rhubarb's in-betweens, files laid out as Rhubarb writes
them, and viseme weights that sum to 1."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avdb.retarget.mouth import OCULUS_VISEMES, RHUBARB_SHAPES, mouth_cues, oculus_visemes

BILABIAL = {"p", "b", "m"}
OPEN_VOWEL = {"aa", "ae", "ah", "aw", "ay"}


@pytest.fixture(scope="module")
def takes(built_store):
    from avdb.exports import run_animations

    store, _ = built_store
    return run_animations(store, "paper")


def cues_of(a):
    from avdb.formats.rhubarb import cues_of as _cues

    return _cues(a)


def dominant(cues, a, b):
    """The shape covering most of [a, b) s."""
    cover: dict[str, float] = {}
    for s, e, v in cues:
        o = min(e / 100, b) - max(s / 100, a)
        if o > 0:
            cover[v] = cover.get(v, 0) + o
    return max(cover, key=cover.get)


def test_cues_tile_the_recording(takes):
    for a in takes:
        cues = cues_of(a)
        assert cues[0][0] == 0
        assert cues[-1][1] == int(np.floor(a.duration_s * 100 + 1e-6))
        assert all(c[1] == d[0] for c, d in zip(cues, cues[1:]))      # contiguous
        assert all(c[1] > c[0] for c in cues) and {c[2] for c in cues} <= set(RHUBARB_SHAPES)
        assert all(c[2] != d[2] for c, d in zip(cues, cues[1:]))      # one line per change


def test_closed_on_bilabials_open_on_open_vowels(takes):
    bil = opn = bil_a = opn_cd = 0
    for a in takes:
        cues = cues_of(a)
        for p, s, e in a.phones:
            if p in BILABIAL:
                bil += 1
                bil_a += dominant(cues, s, e) == "A"
            elif p in OPEN_VOWEL:
                opn += 1
                opn_cd += dominant(cues, s, e) in ("C", "D")
    assert bil >= 5 and opn >= 5
    assert bil_a / bil >= 0.8 and opn_cd / opn >= 0.7, (bil_a, bil, opn_cd, opn)


def test_no_jump_without_its_in_between(takes):
    """Rhubarb never jumps A/B ↔ D or C/D ↔ F directly: it puts C, resp. E, in between."""
    for a in takes:
        cues = cues_of(a)
        for c, d in zip(cues, cues[1:]):
            pair = {c[2], d[2]}
            assert not ("D" in pair and pair & {"A", "B"}), (a.name, c, d)
            assert not ("F" in pair and pair & {"C", "D"}), (a.name, c, d)


def test_anticipation_and_in_betweens_on_a_known_sequence():
    phones = [("sil", 0.0, 0.3), ("aa", 0.3, 0.6), ("m", 0.6, 0.72), ("aa", 0.72, 1.0), ("uw", 1.0, 1.3),
              ("sil", 1.3, 1.5)]
    t = np.arange(0, 1.5, 1 / 75)
    cues = mouth_cues(phones, duration_s=1.5, times=t, jaw_open=np.full(len(t), 0.9), protrusion=np.full(len(t), 0.8))
    shapes = [c[2] for c in cues]
    assert shapes == ["X", "D", "C", "A", "C", "D", "E", "F", "X"], cues
    assert cues[1][0] == 26                       # the vowel's cue starts 40 ms before its sound
    a = cues[shapes.index("A")]
    assert a[0] < 60 < a[1]                       # the closure anticipates the /m/


def test_rhubarb_files_exactly_as_rhubarb_writes_them(takes, tmp_path):
    from avdb.formats.animation import write_animation

    a = takes[0]
    write_animation(tmp_path / "x.rhubarb.json", a)
    write_animation(tmp_path / "x.rhubarb.tsv", a)
    text = (tmp_path / "x.rhubarb.json").read_text(encoding="utf-8")
    lines = text.split("\n")
    assert lines[:3] == ["{", '  "metadata": {', f'    "soundFile": {json.dumps(a.audio_path)},']
    assert re.fullmatch(r'    "duration": \d+\.\d\d', lines[3]) and lines[4:6] == ["  },", '  "mouthCues": [']
    cue_lines = lines[6:-4]
    assert all(re.fullmatch(r'    \{ "start": \d+\.\d\d, "end": \d+\.\d\d, "value": "[A-HX]" \},?', ln)
               for ln in cue_lines)
    assert text.endswith("\n  ]\n}\n")
    doc = json.loads(text)
    assert doc["mouthCues"][0]["start"] == 0 and doc["mouthCues"][-1]["end"] == doc["metadata"]["duration"]
    tsv = (tmp_path / "x.rhubarb.tsv").read_text(encoding="utf-8").splitlines()
    assert tsv[0] == "0.00\t" + doc["mouthCues"][0]["value"]
    assert all(re.fullmatch(r"\d+\.\d\d\t[A-HX]", ln) for ln in tsv)
    assert tsv[-1] == f"{doc['metadata']['duration']:.2f}\tX" and len(tsv) == len(doc["mouthCues"]) + 1
    assert [float(ln.split()[0]) for ln in tsv[:-1]] == [c["start"] for c in doc["mouthCues"]]


PHONES = st.sampled_from(["sil", "p", "b", "m", "aa", "ae", "iy", "uw", "ow", "f", "l", "s", "t", "er", "ao"])


@settings(max_examples=150, deadline=None, derandomize=True, database=None)   # the same examples in CI
@given(st.lists(st.tuples(PHONES, st.floats(0.005, 0.4)), min_size=1, max_size=25),
       st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 0.3))
def test_any_phone_sequence_gives_contiguous_cues(seq, jaw, pro, tail):
    t0, phones = 0.0, []
    for p, d in seq:
        phones.append((p, t0, t0 + d))
        t0 += d
    duration = t0 + tail
    times = np.arange(0, duration, 1 / 75)
    cues = mouth_cues(phones, duration_s=duration, times=times, jaw_open=np.full(len(times), jaw),
                      protrusion=np.full(len(times), pro))
    assert cues[0][0] == 0 and cues[-1][1] == int(np.floor(duration * 100 + 1e-6))
    assert all(c[1] == d[0] and c[1] > c[0] for c, d in zip(cues, cues[1:]))
    assert cues[-1][1] > cues[-1][0] or len(cues) == 1


def test_visemes_sum_to_one_and_follow_the_phones(takes, tmp_path):
    from avdb.formats.animation import write_animation
    from avdb.formats.visemes import visemes_of

    a = takes[0]
    write_animation(tmp_path / "x.visemes.json", a, fps=50)
    doc = json.loads((tmp_path / "x.visemes.json").read_text(encoding="utf-8"))
    assert doc["fps"] == 50 and doc["visemes"] == list(OCULUS_VISEMES) == ["sil", "PP", "FF", "TH", "DD", "kk",
                                                                            "CH", "SS", "nn", "RR", "aa", "E",
                                                                            "ih", "oh", "ou"]
    V = np.array(doc["frames"])
    assert V.shape == (int(np.ceil(a.duration_s * 50 - 1e-9)) + 1, 15)
    assert np.allclose(V.sum(1), 1, atol=2e-3) and V.min() >= 0 and V.max() <= 1
    hits = total = 0
    for b in takes:
        W = visemes_of(b)
        for p, s, e in b.phones:
            if p in BILABIAL:
                mid = np.argmin(np.abs(b.times - (s + e) / 2 + 0.04))
                total += 1
                hits += OCULUS_VISEMES[int(np.argmax(W[mid]))] == "PP"
    assert total >= 5 and hits / total >= 0.8


def test_visemes_without_phones_are_silence():
    t = np.arange(20) / 75
    z = np.zeros(20)
    W = oculus_visemes([], times=t, jaw_open=z, lips_apart=z, protrusion=z, stretch=z)
    assert np.allclose(W[:, 0], 1) and np.allclose(W.sum(1), 1)
