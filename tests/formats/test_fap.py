"""MPEG-4 .fap files: round trip and real-world quirks; CSV/JSON export."""

from __future__ import annotations

import json

import numpy as np
import pytest

from avdb.config import FAP_IDS
from avdb.errors import InputError
from avdb.formats.fap import read_fap, write_fap
from avdb.formats.stream import write_csv, write_json


def test_write_read_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    faps = np.round(rng.normal(0, 100, size=(20, 15)))
    faps[:, FAP_IDS.index(15)] = np.nan        # not captured → not masked
    write_fap(tmp_path / "a.fap", faps, fps=75, name="take one")
    s = read_fap(tmp_path / "a.fap")
    assert s.name == "take one" and s.fps == 75 and list(s.frames) == list(range(20))
    np.testing.assert_array_equal(s.select(), faps)


REAL_STYLE = """# exported by a facial animation engine
# comment lines may appear anywhere
2.1 my speaker take 3 25 2
0 1 1 1 """ + " ".join(["0"] * 44 + ["1"] * 1 + ["0"] * 20) + """
10 1 2 50 0   3 40 0 0 1 0   120 -15
# a comment between frames
0 0 1 """ + " ".join(["0"] * 44 + ["1"] + ["0"] * 20) + """
11 -20 9
"""


def test_reader_takes_69_flags_spaced_names_multi_token_faps_and_comments(tmp_path):
    p = tmp_path / "real.fap"
    p.write_text(REAL_STYLE, encoding="ascii")
    s = read_fap(p)
    assert s.name == "my speaker take 3" and s.fps == 25
    assert list(s.frames) == [10, 11]
    # frame 10: FAP 1 (4 tokens) = 1, FAP 2 (6 tokens) = 3, FAP 3 = 120, FAP 48 = -15 ... with the
    # 69-flag mask's leading slot dropped, flags 1..68 are FAP 1..68
    assert s.values[0, 0] == 1 and s.values[0, 1] == 3 and s.values[0, 2] == 120
    assert s.values[0, 47] == -15
    assert s.values[1, 2] == -20 and s.values[1, 47] == 9 and np.isnan(s.values[1, 0])


def test_reader_refuses_decreasing_frames(tmp_path):
    p = tmp_path / "bad.fap"
    mask = " ".join(["0", "0", "1"] + ["0"] * 65)
    p.write_text(f"2.1 x 25 2\n{mask}\n5 10\n{mask}\n4 11\n", encoding="ascii")
    with pytest.raises(InputError, match=r"bad.fap \(line 5\): frame number 4 does not increase"):
        read_fap(p)


def test_csv_and_json_export(tmp_path):
    t = np.arange(3) / 75
    f = np.arange(45, dtype=float).reshape(3, 15)
    f[:, 2] = np.nan
    write_csv(tmp_path / "a.csv", t, f)
    lines = (tmp_path / "a.csv").read_text().splitlines()
    assert lines[0].startswith("t_s,fap3,fap14,fap15") and lines[1].split(",")[3] == ""
    write_json(tmp_path / "a.json", t, f, [{"unit_id": 1}], {"fps": 75})
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["frames"][2]["fap"][0] == 30 and doc["frames"][0]["fap"][2] is None and doc["units"][0]["unit_id"] == 1
