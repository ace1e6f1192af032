"""Issue 29: ``--fps`` is a finite number from 1 to 1000, checked once (``check_fps``, the ``--fps``
option's callback) for every command and mode. The probe found ``nan`` → ValueError, ``inf`` →
OverflowError, ``1e9`` → a 28.5 GiB allocation, and the batch mode ignoring all of them."""

from __future__ import annotations

import math

import pytest

from avdb.errors import AvdbError
from avdb.formats.suffixes import FPS_RANGE, check_fps
from tests.cli_runner import run_avdb

BAD = ("nan", "inf", "-inf", "0", "-1", "0.5", "1001", "1e9")


@pytest.mark.parametrize("value", BAD)
def test_check_fps_refuses(value):
    with pytest.raises(AvdbError, match=r"--fps .*from 1 to 1000") as e:
        check_fps(float(value))
    assert "\n" not in str(e.value)


def test_check_fps_accepts_the_range():
    lo, hi = FPS_RANGE
    assert check_fps(lo) == 1.0 and check_fps(hi) == 1000.0 and check_fps("29.97") == 29.97
    with pytest.raises(AvdbError, match="not a number"):
        check_fps("fast")
    assert math.isfinite(check_fps(60))


@pytest.fixture(scope="module")
def db(built_store):
    store, _ = built_store
    store.close()
    return store.path


@pytest.mark.parametrize("value", BAD)
def test_every_command_and_mode_refuses_a_bad_fps(db, demo_corpus, tmp_path, value):
    wav, tg = demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "a.wav").write_bytes(wav.read_bytes())
    (tmp_path / "in" / "a.TextGrid").write_bytes(tg.read_bytes())
    (tmp_path / "m.tsv").write_text(f"audio\tlabels\n{wav}\t{tg}\n")
    cases = {
        "synth file": ("synth", wav, "--labels", tg, "-o", tmp_path / "x.fap"),
        "synth folder": ("synth", tmp_path / "in", "-o", tmp_path / "out"),
        "synth manifest": ("synth", tmp_path / "m.tsv", "-o", tmp_path / "out", "--format", "fap,mp4"),
        "export take": ("export", "--run", "paper", "--take", "t001_r1", "-o", tmp_path / "x.mp4"),
        "export all": ("export", "--run", "paper", "-o", tmp_path / "all.csv"),
    }
    for what, args in cases.items():
        r = run_avdb(*args, f"--fps={value}", "--db", db)
        assert r.returncode == 1, (what, r.stdout, r.stderr)
        assert r.stderr.startswith("error: --fps ") and r.stderr.count("\n") == 1, (what, r.stderr)
        assert "from 1 to 1000" in r.stderr and "Traceback" not in r.stderr, (what, r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "m.tsv"]       # nothing written


def test_a_separate_negative_value_is_refused_too(db, tmp_path):
    r = run_avdb("export", "--run", "paper", "--take", "t001_r1", "-o", tmp_path / "x.fap", "--fps", "-1",
                 "--db", db)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr


def test_the_ends_of_the_range_are_written(db, tmp_path):
    from avdb.formats.fap import read_fap

    for fps in ("1", "1000"):
        r = run_avdb("export", "--run", "paper", "--take", "t001_r1", "-o", tmp_path / f"x{fps}.fap", "--fps", fps,
                     "--db", db)
        assert r.returncode == 0, r.stderr
        assert read_fap(tmp_path / f"x{fps}.fap").fps == float(fps)


def test_the_library_checks_it_too(built_store, tmp_path):
    from avdb.exports import export_run

    store, _ = built_store
    with pytest.raises(AvdbError, match="from 1 to 1000"):
        export_run(store, "paper", tmp_path / "x.fap", take="t001_r1", fps=float("nan"))
    assert not list(tmp_path.iterdir())
