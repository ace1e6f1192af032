"""Featurize: head motion removal, axes, upright levelling, FAP signs, FAPU, MFCC, unit vectors."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import FAP_IDS, MfccConfig
from avdb.corpus.demo.markers import FACE, HEAD, face_markers, rotation
from avdb.featurize.fap import FAP_TABLE, apply_axes, faps, fapu, upright_rotation
from avdb.featurize.head_motion import remove_head_motion, rigid_fit
from avdb.featurize.mfcc import mfcc
from avdb.featurize.units import acoustic_vectors, edge_faps


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def test_rigid_motion_is_removed_exactly(rng):
    markers = rng.normal(0, 50, size=(12, 3))
    head = [0, 1, 2, 3, 4]
    n = 20
    R = np.stack([random_rotation(rng) for _ in range(n)])
    t = rng.normal(0, 100, size=(n, 3))
    moved = np.einsum("nij,kj->nki", R, markers) + t[:, None, :]
    back = remove_head_motion(moved, head, markers[head])
    assert np.abs(back - markers[None]).max() < 1e-6


def test_reflection_case_gives_a_rotation_not_a_mirror(rng):
    # Nearly coplanar head markers with noise make the SVD solution a reflection without the fix.
    p = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0], [5, 5, 0.0]])
    q = p * np.array([1, 1, -1]) + rng.normal(0, 0.01, p.shape)
    R, _ = rigid_fit(p, q[None])
    assert np.linalg.det(R[0]) == pytest.approx(1.0)
    assert np.allclose(R[0] @ R[0].T, np.eye(3), atol=1e-9)


def test_axes_map_that_is_not_its_own_inverse():
    # capture x forward, y toward the face's right, z up  ->  MPEG-4 x = -y, y = z, z = x
    capture = np.array([[1.0, 2.0, 3.0]])
    out = apply_axes(capture, ("-y", "z", "x"))
    assert out.tolist() == [[-2.0, 3.0, 1.0]]
    # and a cyclic map (its inverse is a different map)
    assert apply_axes(capture, ("z", "x", "y")).tolist() == [[3.0, 1.0, 2.0]]


def test_upright_rotation_levels_the_eye_line():
    yaw_roll = rotation(np.array([0.1]), np.array([0.0]), np.array([0.08]))[0]
    left, right = yaw_roll @ np.array([32.0, 35, -22]), yaw_roll @ np.array([-32.0, 35, -22])
    R = upright_rotation(left, right)
    e = R @ (left - right)
    assert np.allclose(e / np.linalg.norm(e), [1, 0, 0], atol=1e-12)


def _neutral():
    return {fdp: np.array(pos, float) for fdp, (_, pos) in FACE.items()}


def test_fapu_from_a_known_neutral_face():
    units, source = fapu(_neutral())
    assert units["MNS"] == pytest.approx(30.0 / 1024)
    assert units["MW"] == pytest.approx(50.0 / 1024)
    assert units["ENS"] == pytest.approx(35.0 / 1024)
    assert units["ES"] == pytest.approx(64.0 / 1024)
    assert "neutral" in source
    over, src = fapu(_neutral(), {"MNS0": 40.0})
    assert over["MNS"] == pytest.approx(40 / 1024) and "MNS=[fapu]" in src


@pytest.mark.parametrize("fap_id", FAP_IDS)
def test_fap_signs_follow_the_table(fap_id):
    """Moving each FAP's FDP along its axis in the table's direction gives a positive FAP."""
    fdp, unit, axis, sign = FAP_TABLE[fap_id]
    neutral = _neutral()
    units, _ = fapu(neutral)
    pos = {k: v[None, :].copy() for k, v in neutral.items()}
    step = np.zeros(3)
    step[axis] = 1.0
    pos[fdp] = pos[fdp] + sign * step           # e.g. FAP 3: 2.1 moves down (−y)
    out = faps(pos, neutral, units)[0]
    j = FAP_IDS.index(fap_id)
    assert out[j] == pytest.approx(1.0 / units[unit])
    others = [k for k, f in enumerate(FAP_IDS) if FAP_TABLE[f][0] != fdp]
    assert np.all(out[others] == 0)


def test_named_directions():
    neutral = _neutral()
    units, _ = fapu(neutral)
    pos = {k: v[None, :].copy() for k, v in neutral.items()}
    pos["2.1"][0, 1] -= 3.0       # chin down
    pos["8.3"][0, 0] += 2.0       # left corner toward the face's left
    out = dict(zip(FAP_IDS, faps(pos, neutral, units)[0]))
    assert out[3] > 0 and out[53] > 0


@pytest.fixture(scope="module")
def clean_corpus(tmp_path_factory):
    """Head motion on; noise and occlusion gaps off (so that FAPs can be compared exactly)."""
    from avdb.corpus.demo import DemoConfig, generate_corpus

    return generate_corpus(tmp_path_factory.mktemp("clean"),
                           DemoConfig(sentences=2, reps=2, test_sentences=1, seed=3, noise_mm=0.0, gaps=False))


def test_turned_and_rolled_face_gives_the_same_faps(clean_corpus, tmp_path):
    """A whole capture turned (yaw) and rolled a few degrees from the cameras gives the same FAPs:
    the eye-line levelling undoes it. (The smallest rotation that levels the eye line leaves a
    second-order twist about x — about 0.2° here — hence the 1 FAPU bound.)"""
    import shutil

    from avdb.corpus.demo.markers import AXES, to_capture_axes
    from avdb.corpus.mocap import Markers, read_trc, write_trc
    from avdb.corpus.session import load_session
    from avdb.featurize.session import featurize_session

    turned = tmp_path / "turned"
    shutil.copytree(clean_corpus, turned)
    R = rotation(np.array([np.radians(6)]), np.array([0.0]), np.array([np.radians(-4)]))[0]
    for trc in turned.glob("*.trc"):
        m = read_trc(trc)
        mpeg = apply_axes(m.xyz, AXES)
        c = np.array([0.0, -80.0, -90.0])          # the neck
        write_trc(trc, Markers(m.labels, m.rate, to_capture_axes((mpeg - c) @ R.T + c)))
    a = featurize_session(load_session(clean_corpus))
    b = featurize_session(load_session(turned))
    assert "eye line levelled" in b.neutral_source
    for ta, tb in zip(a.takes, b.takes):
        assert np.nanmax(np.abs(ta.fap - tb.fap)) < 1.0



def test_faps_recovered_from_markers_match_the_truth(clean_corpus):
    """FAPs from noise-free markers (with head motion) match the generator's ground truth to
    0.5 FAPU with the marker low-pass off, and to 1 FAPU RMS with it on (the truth's closures
    carry a little energy above 12 Hz)."""
    import dataclasses

    from avdb.corpus.demo.generate import read_truth
    from avdb.corpus.session import load_session
    from avdb.featurize.session import featurize_session

    data = load_session(clean_corpus)
    raw = dataclasses.replace(data, spec=dataclasses.replace(data.spec, lowpass_hz=0.0))
    for d, bound in ((raw, None), (data, 1.0)):
        for take, tf in zip(d.takes, featurize_session(d).takes):
            _, truth = read_truth(clean_corpus / f"{take.name}.faps.csv")
            if bound is None:
                assert np.abs(tf.fap - truth).max() < 0.5, take.name
            else:
                assert np.sqrt(np.mean((tf.fap - truth) ** 2)) < bound, take.name


def test_mfcc_frame_count_and_timing():
    cfg = MfccConfig()
    sr = cfg.sample_rate
    t = np.arange(int(1.0 * sr)) / sr
    y = np.sin(2 * np.pi * 440 * t).astype(np.float32)
    y[sr // 2:] = 0.0                               # tone, then silence from 0.5 s
    times, c = mfcc(y, cfg=cfg)
    assert c.shape == (101, 16)
    assert times[1] - times[0] == pytest.approx(0.010)
    assert times[0] == 0.0                           # frame k is centred at k · hop
    # The 27 ms window centred at k·hop: frames up to 0.48 s see only the tone, from 0.52 s only
    # silence.
    tone, silence = c[10], c[90]
    gap = np.linalg.norm(silence - tone)
    assert np.linalg.norm(c[48] - tone) < 0.05 * gap
    assert np.linalg.norm(c[52] - silence) < 0.05 * gap
    assert np.linalg.norm(c[50] - tone) > 0.05 * gap     # the frame centred on the edge sees both


def test_unit_vectors_for_very_short_phones():
    t = np.arange(0, 1, 0.01)
    x = np.column_stack([t * 10] + [np.zeros_like(t)] * 15)
    # a 12 ms phone holds at most one frame: thirds are interpolated, in time order
    a = acoustic_vectors(t, x, np.array([0.503]), np.array([0.515]))
    thirds = a[0, [0, 16, 32]]
    assert np.all(np.diff(thirds) > 0)
    assert thirds == pytest.approx([5.05, 5.09, 5.13], abs=0.01)
    f0, f1 = edge_faps(t, np.column_stack([t] * 15), np.array([0.2]), np.array([0.4]))
    assert f0[0, 0] == pytest.approx(0.2) and f1[0, 0] == pytest.approx(0.4)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def test_face_markers_place_fdps_by_fap_times_fapu():
    f = np.zeros((1, 15))
    f[0, FAP_IDS.index(3)] = 100.0                   # open jaw 100 MNS
    m = face_markers(f)
    labels = [lab for lab, _ in FACE.values()] + list(HEAD)
    chin = m[0, labels.index("CHIN")]
    assert chin[1] == pytest.approx(-62.0 - 100 * 30 / 1024)


@pytest.mark.xdist_group("librosa")     # one worker compiles librosa's numba kernels (pyproject.toml)
def test_mfcc_equals_librosa_feature_mfcc():
    """The numpy MFCC with librosa's bases is librosa.feature.mfcc (float32 rounding of the DCT)."""
    import librosa

    from avdb.config import MfccConfig

    cfg = MfccConfig()
    rng = np.random.default_rng(3)
    y = (rng.normal(size=16000 * 2) * np.hanning(32000)).astype(np.float32)
    _, c = mfcc(y, cfg=cfg)
    ref = librosa.feature.mfcc(y=y, sr=cfg.sample_rate, n_mfcc=cfg.n_mfcc + 1, n_fft=512, hop_length=160,
                               win_length=432, n_mels=cfg.n_mels, fmin=cfg.fmin, fmax=cfg.fmax)[1:].T
    assert c.shape == ref.shape
    np.testing.assert_allclose(c, ref, rtol=1e-4, atol=1e-3 * np.abs(ref).max() * 1e-2)
