"""The drawn lips never cross (issue 25): the upper outline lies above the lower at every x on every
frame, for constructed, synthesized and recorded streams (HPRC's real lips when present)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import FAP_COLUMNS, FAP_IDS
from avdb.render.face import FRONT, control_displacements, lip_gaps, pose, speaker_scale, uncrossed
from tests.conftest import REAL

C = {f: FAP_IDS.index(f) for f in FAP_IDS}


def crossing_by_x(faps, fapu=None) -> float:
    """The most the drawn upper outer/inner lip dips below the lower one, over a dense x grid (mm; ≤ 0:
    never), measured on the posed outlines themselves (not on the facing pairs lip_gaps uses)."""
    D = control_displacements(faps, {k: v for k, v in (fapu or {}).items() if v} or {})
    worst = -np.inf
    for o in FRONT[:2]:
        P = pose(o, D, speaker_scale(fapu))
        half = len(o.v0) // 2
        for p in P:
            up, low = p[: half + 1], np.vstack([p[half:], p[:1]])[::-1]
            lo_x, hi_x = max(up[0, 0], low[0, 0]), min(up[-1, 0], low[-1, 0])
            x = np.linspace(lo_x, hi_x, 200)[1:-1]
            worst = max(worst, float(np.max(np.interp(x, low[:, 0], low[:, 1]) - np.interp(x, up[:, 0], up[:, 1]))))
    return worst


def test_pressed_lips_are_drawn_touching_not_through():
    F = np.zeros((4, 15))
    F[1, [C[51], C[52]]] = 100.0                      # past the inner lips' neutral gap (2 mm ≈ 68 FAPU)
    F[2, [C[51], C[52], C[55], C[56], C[57], C[58]]] = 400.0      # far past the outer gap too
    F[3, [C[51], C[52]]] = -100.0                     # wide open
    assert crossing_by_x(F[1:3]) > 1.0
    U = uncrossed(F)
    assert crossing_by_x(U) <= 1e-6
    assert lip_gaps(U)[1:3].min() == pytest.approx(0.0, abs=1e-6)        # touching, pressed
    np.testing.assert_array_equal(U[[0, 3]], F[[0, 3]])                  # frames that do not cross: as they are
    assert U[1, C[51]] == pytest.approx(U[1, C[52]])                     # the frame's own shape, scaled
    nan = F.copy()
    nan[:, [C[55], C[56], C[57], C[58]]] = np.nan     # a midsagittal capture: NaN stays NaN
    assert np.isnan(uncrossed(nan)[:, C[55]]).all() and lip_gaps(uncrossed(nan)).min() >= -1e-9


def test_the_players_synthesized_and_recorded_lips_never_cross(built_store, tmp_path):
    from avdb.reports import context as ctx
    from avdb.reports.render import take_page

    store, _ = built_store
    with store.connect() as conn:
        from avdb.store import runs_io

        rid = int(runs_io.run_row(conn, "paper")["id"])
        takes = ctx.take_list(conn, rid, "test")
        (tmp_path / "audio").mkdir()
        for t in takes:
            page = take_page(conn, rid, "paper", "test", t, tmp_path)
            fapu = page.player["fapu"]
            for which in ("recorded", "synth"):
                F = np.array([[np.nan if v is None else v for v in row] for row in page.player[which]["faps"]])
                assert len(F) > 10
                assert lip_gaps(F, fapu).min() >= -0.01            # stream_json rounds to 0.1 FAPU
                assert crossing_by_x(F, fapu) <= 0.01


@pytest.mark.skipif(not (REAL / "hprc").exists(), reason="../shared/data/real/hprc is not present")
def test_real_hprc_lips_are_drawn_without_crossing(tmp_path):
    from avdb.importer import import_path
    from avdb.reports.context import session_player
    from avdb.store import init_store
    from avdb.store.db import fetch_arrays

    store = init_store(tmp_path / "h.duckdb")
    import_path(store, REAL / "hprc", fmt="hprc")
    with store.connect() as conn:
        for tid in fetch_arrays(conn, "SELECT id FROM takes ORDER BY id")["id"][:3]:
            rec = fetch_arrays(conn, f"SELECT {', '.join(FAP_COLUMNS)} FROM fap_frames WHERE take_id = ? "
                               "ORDER BY frame", (int(tid),))
            F = np.column_stack([rec[c] for c in FAP_COLUMNS])
            fapu = session_player(conn, int(tid))["fapu"]
            pressed = F.copy()                        # the lips pushed 300 FAPU further together
            pressed[:, [C[51], C[52]]] += 150.0
            assert lip_gaps(pressed, fapu).min() < 0
            for stream in (F, pressed):
                assert lip_gaps(uncrossed(stream, fapu), fapu).min() >= -1e-6
    store.close()
