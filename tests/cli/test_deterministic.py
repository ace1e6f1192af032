"""The same command on the same store prints (and writes) the same bytes every time (issue 27).

Each command runs twice and the outputs are compared byte for byte, timestamps left out (a run's
``created_at`` and an evaluation's wall-clock figures are the only values allowed to differ):
``avdb info --json``, ``avdb evaluate --json`` of one stored run, ``avdb sql --json`` and
``avdb synth FILE -o`` of every output format.
"""

from __future__ import annotations

import re
import shutil

import pytest

from avdb.formats.suffixes import FORMATS
from tests.cli_runner import run_avdb

# ISO date-times ("2026-12-16 23:04:37", "2026-12-16T23:04:37.123"): the clock, not the content
STAMP = re.compile(r"\d{4}-\d\d-\d\d[ T]\d\d:\d\d:\d\d(?:\.\d+)?")


def _same_twice(*args) -> str:
    a, b = run_avdb(*args), run_avdb(*args)
    assert a.returncode == 0 and b.returncode == 0, (a.stderr, b.stderr)
    first, second = STAMP.sub("<time>", a.stdout), STAMP.sub("<time>", b.stdout)
    assert first == second, f"avdb {' '.join(map(str, args))} printed different output the second time"
    return first


@pytest.fixture(scope="module")
def db(built_store, tmp_path_factory):
    """A copy of the built demo store (``evaluate`` rewrites its scores; the shared one stays as it is)."""
    store, _ = built_store
    with store.begin() as conn:
        conn.exec_driver_sql("CHECKPOINT")
    dest = tmp_path_factory.mktemp("det") / "avdb.duckdb"
    shutil.copy(store.path, dest)
    return dest


def test_info_json_is_the_same_every_time(db):
    out = _same_twice("info", "--json", "--db", db)
    assert '"phone_inventory"' in out and '"labels"' in out


def test_evaluate_json_of_a_stored_run_is_the_same_every_time(db):
    out = _same_twice("evaluate", "--run", "paper", "--json", "--db", db)
    assert '"baselines"' in out and '"cc_mean"' in out


@pytest.mark.parametrize("query", [
    "SELECT phone, count(*) AS n FROM phones GROUP BY 1 ORDER BY 2 DESC, 1",
    "SELECT * FROM synth_units ORDER BY run_id, take_id, target_idx",
    "SELECT s.name, count(*) AS takes FROM takes t JOIN sessions s ON s.id = t.session_id GROUP BY ALL ORDER BY 1",
])
def test_sql_json_is_the_same_every_time(db, query):
    out = _same_twice("sql", query, "--json", "--db", db)
    assert out.lstrip().startswith("[")


@pytest.mark.parametrize("suffix", sorted(FORMATS))
def test_synth_of_a_file_writes_the_same_bytes_every_time(db, demo_corpus, tmp_path, suffix):
    wav, grid = demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"
    files = []
    for k in (1, 2):
        out = tmp_path / f"run{k}{suffix}"
        # video at 10 frames per second: the same encoder and renderer, a third of the frames to draw
        fps = ("--fps", "10") if suffix == ".mp4" else ()
        r = run_avdb("synth", wav, "--labels", grid, "-o", out, *fps, "--db", db)
        assert r.returncode == 0, r.stderr
        files.append(out.read_bytes())
    assert files[0], f"{suffix}: nothing written"
    # the file's own name may appear in it (a stream's name field): the same in both after this
    first, second = files[0].replace(b"run1", b"run"), files[1].replace(b"run2", b"run")
    assert STAMP.sub("<time>", first.decode("latin-1")) == STAMP.sub("<time>", second.decode("latin-1")), \
        f"avdb synth -o x{suffix} wrote different bytes the second time"
