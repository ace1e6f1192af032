"""The MPEG-4 constants (avdb/mpeg4.py) are defined once; every layer reads the same objects."""

from __future__ import annotations

import numpy as np

from avdb import mpeg4


def test_one_definition_read_everywhere():
    from avdb import config
    from avdb.corpus import session
    from avdb.featurize import fap
    from avdb.render import face

    assert config.FAP_IDS is mpeg4.FAP_IDS and config.FAP_COLUMNS is mpeg4.FAP_COLUMNS
    assert fap.FAP_TABLE is mpeg4.FAP_TABLE and fap.FAP_NAMES is mpeg4.FAP_NAMES
    assert session.FAP_FDPS is mpeg4.FAP_FDPS and face.FDPS is mpeg4.FAP_FDPS


def test_the_tables_agree():
    assert len(mpeg4.FAP_IDS) == 15 and set(mpeg4.FAP_NAMES) == set(mpeg4.FAP_TABLE) == set(mpeg4.FAP_IDS)
    assert mpeg4.FAP_COLUMNS == tuple(f"fap{i}" for i in mpeg4.FAP_IDS)
    assert mpeg4.FAP_FDPS == ("2.1", "2.2", "2.3", "8.1", "8.2", "8.3", "8.4", "8.5", "8.6", "8.7", "8.8")
    assert {u for _, u, _, _ in mpeg4.FAP_TABLE.values()} <= set(mpeg4.FAPU_NAMES)


def test_fapu_and_the_inverse_fap_definition_round_trip():
    from avdb.corpus.demo.markers import FACE
    from avdb.featurize.fap import faps, fapu

    neutral = {k: np.array(v, float) for k, (_, v) in FACE.items()}
    units = mpeg4.fapu_of(neutral)
    measured, _ = fapu(neutral)
    assert units == measured and units["MNS"] == (0.0 - -30.0) / 1024
    rng = np.random.default_rng(3)
    F = rng.normal(0, 100, (6, 15))
    disp = mpeg4.fdp_displacements(F, units)
    pos = {k: neutral[k][None, :] + disp.get(k, np.zeros((6, 3))) for k in neutral}
    back = faps(pos, neutral, units)
    np.testing.assert_allclose(back, F, rtol=1e-4, atol=1e-3)     # float32 FAPs


def test_the_demo_talker_does_not_need_featurize():
    import ast
    from pathlib import Path

    src = Path(mpeg4.__file__).parent / "corpus" / "demo" / "markers.py"
    mods = {n.module for n in ast.walk(ast.parse(src.read_text(encoding="utf-8"))) if isinstance(n, ast.ImportFrom)}
    assert "avdb.mpeg4" in mods and not any(m and m.startswith("avdb.featurize") for m in mods)
