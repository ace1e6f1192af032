"""Rhubarb mouth cues and Oculus visemes: contiguous cues over the whole recording, closed lips on
bilabials and open mouths on open vowels, Rhubarb's in-betweens and timing rules (no cue shorter
than its rule, closures kept, none lost by a 24/25/30 fps importer), files laid out as Rhubarb
writes them, viseme weights that sum to 1, and one closure timing for Rhubarb, visemes and ARKit:
shut until the release."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avdb.config import ExportConfig
from avdb.retarget.mouth import OCULUS_VISEMES, RHUBARB_SHAPES, mouth_cues, oculus_visemes, phone_timing

CFG = ExportConfig()
MIN_CS, MIN_TWEEN_CS = round(CFG.min_cue_s * 100), round(CFG.min_tween_s * 100)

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


def could_be_tween(cues, i) -> bool:
    """Cue i has an in-between's shape and place (C between A/B and D, E between C/D and F)."""
    if i == 0 or i + 1 >= len(cues):
        return False
    pair = {cues[i - 1][2], cues[i + 1][2]}
    return (cues[i][2] == "C" and "D" in pair and bool(pair & {"A", "B"})) or \
        (cues[i][2] == "E" and "F" in pair and bool(pair & {"C", "D"}))


def check_rules(cues):
    """No cue shorter than its rule: in-betweens ≥ min_tween_s, every other cue ≥ min_cue_s (a
    recording too short for one cue is one cue)."""
    if len(cues) == 1:
        return
    for i, (a, b, _) in enumerate(cues):
        rule = MIN_TWEEN_CS if could_be_tween(cues, i) else MIN_CS
        assert b - a >= rule, (i, cues[max(0, i - 2):i + 3])


def test_no_cue_shorter_than_its_rule_and_none_lost_at_film_rates(takes):
    for a in takes:
        cues = cues_of(a)
        check_rules(cues)
        for fps in (24, 25, 30):      # an importer keys each cue on one frame: no two on the same one
            for keyed in (np.round, np.floor):
                frames = keyed(np.array([c[0] for c in cues]) * fps / 100 + 1e-9)
                assert np.all(np.diff(frames) >= 1), (a.name, fps)


def test_no_jump_without_its_in_between_unless_there_is_no_room(takes):
    """Rhubarb never jumps A/B ↔ D or C/D ↔ F directly when it can help it: it puts C, resp. E,
    in between, from the neighbours' time beyond their own minimum (never from a closure)."""
    jumps = tweens = 0
    for a in takes:
        cues = cues_of(a)
        for c, d in zip(cues, cues[1:]):
            pair = {c[2], d[2]}
            if ("D" in pair and pair & {"A", "B"}) or ("F" in pair and pair & {"C", "D"}):
                jumps += 1
                room = (0 if c[2] == "A" else c[1] - c[0] - MIN_CS) + (0 if d[2] == "A" else d[1] - d[0] - MIN_CS)
                assert room < MIN_TWEEN_CS, (a.name, c, d)
        tweens += sum(could_be_tween(cues, i) for i in range(len(cues)))
    assert tweens > jumps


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
def test_any_phone_sequence_gives_contiguous_cues_by_the_rules(seq, jaw, pro, tail):
    t0, phones = 0.0, []
    for p, d in seq:
        phones.append((p, t0, t0 + d))
        t0 += d
    duration = t0 + tail
    times = np.arange(0, duration, 1 / 75)
    cues = mouth_cues(phones, duration_s=duration, times=times, jaw_open=np.full(len(times), jaw),
                      protrusion=np.full(len(times), pro))
    end = int(np.floor(duration * 100 + 1e-6))
    assert cues[0][0] == 0 and cues[-1][1] == end
    assert all(c[1] == d[0] and c[1] > c[0] for c, d in zip(cues, cues[1:]))
    assert cues[-1][1] > cues[-1][0] or len(cues) == 1
    check_rules(cues)
    if end >= MIN_CS:
        for fps in (24, 25, 30):
            frames = np.round(np.array([c[0] for c in cues]) * fps / 100 + 1e-9)
            assert np.all(np.diff(frames) >= 1)
    # closures are kept: every bilabial that lasts a centisecond on screen is shut before its release
    for p, a, b in phone_timing(phones):
        lo, hi = min(round(a * 100), end), min(round(b * 100), end)
        if p in BILABIAL and hi > lo:
            assert any(c[2] == "A" and c[0] <= hi - 1 < c[1] for c in cues), (p, a, b, cues)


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
    assert V.shape == (int(np.floor(a.duration_s * 50 + 1e-9)) + 1, 15)          # the frame grid k / 50
    assert np.allclose(V.sum(1), 1, atol=2e-3) and V.min() >= 0 and V.max() <= 1
    hits = total = 0
    for b in takes:
        W = visemes_of(b)
        for p, s_, e in b.phones:
            if p in BILABIAL:
                mid = np.argmin(np.abs(b.times - (s_ + e) / 2))
                total += 1
                hits += OCULUS_VISEMES[int(np.argmax(W[mid]))] == "PP"
    assert total >= 5 and hits == total


def closure_runs(phones):
    """(start_s, release_s, released into speech) of each run of consecutive bilabials."""
    runs, i = [], 0
    while i < len(phones):
        if phones[i][0] in BILABIAL:
            j = i
            while j + 1 < len(phones) and phones[j + 1][0] in BILABIAL:
                j += 1
            runs.append((phones[i][1], phones[j][2], j + 1 < len(phones) and phones[j + 1][0] != "sil"))
            i = j + 1
        else:
            i += 1
    return runs


def test_bilabials_are_shut_in_every_export_until_the_release(takes):
    """Every bilabial of a test take is, at its middle, viseme PP (dominant), Rhubarb A and
    ARKit-closed (JawOpen − MouthClose ≤ 0.05); the three closures end within one frame at 30 fps
    of the release and of one another. (A closure released into rest is left out of the timing:
    there ARKit's mouth stays closed by definition, JawOpen ≈ 0 bounds how far the lips part.)"""
    from avdb.formats.animation import resample
    from avdb.formats.channels import mouth_channels
    from avdb.formats.visemes import visemes_of

    fps, n_runs = 30, 0
    for a in (t for t in takes if t.name.startswith("t")):
        r = resample(a, fps)
        cues, V, ch = cues_of(r), visemes_of(r), mouth_channels(r)
        pp = np.argmax(V, 1) == OCULUS_VISEMES.index("PP")
        shut = ch["lips_apart"] <= 0.05
        for start, release, into_speech in closure_runs(r.phones):
            mid = 0.5 * (start + release)
            k = int(round(mid * fps))
            cue = next(c for c in cues if c[0] <= mid * 100 < c[1])
            assert pp[k] and shut[k] and cue[2] == "A", (a.name, mid)
            if not into_speech:
                continue
            n_runs += 1
            k0 = int(np.ceil(mid * fps))

            def first_open(closed, k0=k0):
                return next((f for f in range(k0, len(closed)) if not closed[f]), len(closed))
            ends = [first_open(pp), first_open(shut), int(np.ceil(cue[1] / 100 * fps - 1e-9))]
            at_release = int(np.ceil(release * fps - 1e-9))
            assert all(abs(e - at_release) <= 1 for e in ends) and max(ends) - min(ends) <= 1, (a.name, release, ends)
    assert n_runs >= 3


def test_visemes_without_phones_are_silence():
    t = np.arange(20) / 75
    z = np.zeros(20)
    W = oculus_visemes([], times=t, jaw_open=z, lips_apart=z, protrusion=z, stretch=z)
    assert np.allclose(W[:, 0], 1) and np.allclose(W.sum(1), 1)
