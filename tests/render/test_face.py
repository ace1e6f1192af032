"""The shared face geometry: linear in the FAPs (so .glb morph targets are exact), the same
matrices for the player, the right parts moving for each FAP, and frames that show it."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import FAP_IDS
from avdb.render import face
from avdb.render.video import render_frames


def col(fap: int) -> int:
    return FAP_IDS.index(fap)


def test_morph_targets_are_the_geometry_for_one_fapu():
    rng = np.random.default_rng(1)
    mesh = face.face_mesh()
    T = mesh.morph_targets()
    assert T.shape == (15, len(mesh.v0), 3) and mesh.faces.max() < len(mesh.v0)
    F = rng.normal(0, 150, (4, 15))
    D = face.control_displacements(F)
    via_targets = np.einsum("nj,jva->nva", F, T)
    via_controls = np.einsum("vc,nca->nva", mesh.W, D)
    assert np.allclose(via_targets, via_controls, atol=1e-6)
    # every FAP moves the mesh, and along its own axis only (open_jaw: y; push_b_lip: z; stretch: x)
    for fap, axis in ((3, 1), (16, 2), (53, 0), (15, 0)):
        t = T[col(fap)]
        assert np.abs(t).max() > 0.01
        assert np.abs(np.delete(t, axis, axis=1)).max() == 0


def test_lips_part_and_jaw_drops_with_fap3():
    F = np.zeros((1, 15))
    F[0, col(3)] = 400                      # open the jaw …
    F[0, col(52)] = -400                    # … and the lower lip rides on it
    D = face.control_displacements(F)
    inner = {o.name: o for o in face.FRONT}["inner_lips"]
    p0, p1 = face.pose(inner, np.zeros_like(D))[0], face.pose(inner, D)[0]
    bottom = np.argmin(np.abs(p0[:, 0]) + (p0[:, 1] > -30.5) * 100)      # inner lower midpoint
    assert p1[bottom, 1] < p0[bottom, 1] - 10                           # 400 FAPU x 30/1024 mm ≈ 11.7 mm
    jaw = {o.name: o for o in face.FRONT}["jaw"]
    j0, j1 = face.pose(jaw, np.zeros_like(D))[0], face.pose(jaw, D)[0]
    assert (j1[:, 1] <= j0[:, 1] + 1e-9).all() and (j1[:, 1] < j0[:, 1] - 10).any()


def test_player_gets_the_same_matrices():
    g = face.player_geometry()
    assert g["fdps"] == list(face.FDPS) and np.allclose(g["A"], face.control_matrix())
    for packed, o in zip(g["front"] + g["profile"], face.FRONT + face.PROFILE):
        assert packed["name"] == o.name
        assert np.allclose(packed["v0"], o.v0, atol=1e-3) and np.allclose(packed["W"], o.W, atol=1e-4)


def test_midsagittal_streams_are_recognised():
    F = np.full((10, 15), np.nan)
    for f in (3, 14, 16, 17, 51, 52):
        F[:, col(f)] = 1.0
    assert face.is_midsagittal(F)
    F[:, col(53)] = 0.0
    assert not face.is_midsagittal(F)


def test_protrusion_shows_in_the_profile_not_the_front():
    F = np.zeros((2, 15))
    F[1, col(16)] = F[1, col(17)] = 250
    a, b = list(render_frames(F, size=(480, 240)))
    diff = np.abs(a.astype(int) - b.astype(int)).sum(axis=2)
    assert diff[:, 240:].sum() > 50 * 255           # the profile's lips moved forward
    assert diff[:, :240].sum() < 0.05 * diff[:, 240:].sum()


def test_midsagittal_frames_draw_the_profile_alone():
    F = np.full((2, 15), np.nan)
    F[:, col(3)] = [0, 300]
    F[:, col(52)] = [0, -300]
    a, b = list(render_frames(F, size=(480, 240)))
    ink = (a.astype(int).sum(axis=2) < 300)
    assert ink[:, :100].sum() == 0                   # no front face on the left
    assert ink[:, 120:].sum() > 200
    assert np.abs(a.astype(int) - b.astype(int)).sum() > 50 * 255


@pytest.mark.parametrize("fapu", [None, {"MNS": 40 / 1024, "MW": 60 / 1024}, {"MNS": 35 / 1024}])
def test_speaker_scale(fapu):
    s = face.speaker_scale(fapu)
    if fapu is None:
        assert np.allclose(s, 1)
    else:
        assert s[1] == pytest.approx(fapu["MNS"] * 1024 / face.MNS0_MM)
        assert s[0] == pytest.approx(fapu.get("MW", fapu["MNS"] * face.MW0_MM / face.MNS0_MM) * 1024 / face.MW0_MM)
