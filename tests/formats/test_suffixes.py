"""The output-format registry: every format written through its one entry, at its default rate,
with what it needs; the suffix rules and the help text come from the same entries."""

from __future__ import annotations

from dataclasses import replace

import pytest

from avdb.config import ExportConfig
from avdb.errors import AvdbError
from avdb.formats.animation import format_of, write_animation
from avdb.formats.suffixes import CALIBRATED_SUFFIXES, FORMATS, FPS_HELP, OUT_HELP, STREAM_SUFFIXES, SUFFIXES


@pytest.fixture(scope="module")
def take(built_store):
    from avdb.exports import run_animations

    store, _ = built_store
    (a,) = run_animations(store, "paper", take="t001_r1")
    return a


@pytest.mark.parametrize("suffix", sorted(FORMATS))
def test_every_format_is_written_at_its_default_rate(take, tmp_path, suffix):
    fmt = FORMATS[suffix]
    res = write_animation(tmp_path / f"t{suffix}", replace(take, fps=None))
    assert res["format"] == suffix and (tmp_path / f"t{suffix}").stat().st_size > 0
    assert res["fps"] == fmt.default_fps(ExportConfig()) and res["frames"] > 0


@pytest.mark.parametrize("suffix", CALIBRATED_SUFFIXES)
def test_a_format_that_needs_the_calibration_says_so_without_it(take, tmp_path, suffix):
    with pytest.raises(AvdbError, match="no ARKit calibration"):
        write_animation(tmp_path / f"t{suffix}", replace(take, calibration=None))


def test_the_longest_suffix_wins_and_every_suffix_is_known():
    assert format_of("a.arkit.csv") == ".arkit.csv" and format_of("a.csv") == ".csv"
    assert format_of("A.RHUBARB.TSV") == ".rhubarb.tsv" and format_of("x.visemes.json") == ".visemes.json"
    assert set(SUFFIXES) == set(FORMATS) and set(STREAM_SUFFIXES) == {".fap", ".csv", ".json"}
    assert set(CALIBRATED_SUFFIXES) == {s for s, f in FORMATS.items() if "calibration" in f.needs}
    with pytest.raises(AvdbError, match="must end in one of"):
        format_of(".csv")                      # a suffix alone is no file name


def test_the_help_lists_every_format_and_its_own_rate():
    for s in FORMATS:
        assert s in OUT_HELP
    cfg = ExportConfig()
    assert f"default: {cfg.fps:g}" in FPS_HELP and f".arkit.csv {cfg.arkit_fps:g}" in FPS_HELP
    assert f".mp4 {cfg.video_fps:g}" in FPS_HELP
