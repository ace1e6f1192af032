"""What a new user meets first: sql, split semantics, wording, progress, leftovers (issue 13)."""

from __future__ import annotations

import io
import json

import pytest

from tests.cli_runner import run_avdb as avdb


@pytest.fixture(scope="module")
def imported(tmp_path_factory, demo_corpus):
    db = tmp_path_factory.mktemp("fc") / "c.duckdb"
    r = avdb("import", demo_corpus, "--db", db)
    assert r.returncode == 0, r.stderr
    return db, r


def test_import_says_what_its_frame_counts_count(imported):
    db, r = imported
    info = json.loads(avdb("info", "--json", "--db", db).stdout)
    line = r.stdout.splitlines()[0]
    assert f"{info['fap_frames']} motion frames at 75 Hz (one FAP row each)" in line
    assert f"{info['mfcc_frames']} MFCC frames" in line and "15 takes" in line


def test_sql_is_read_only_and_prints_rows(imported):
    db, _ = imported
    r = avdb("sql", "SELECT phone, count(*) AS n FROM phones GROUP BY 1 ORDER BY 2 DESC, 1 LIMIT 3",
             "--json", "--db", db)
    rows = json.loads(r.stdout)
    assert r.returncode == 0 and len(rows) == 3 and set(rows[0]) == {"phone", "n"} and rows[0]["n"] >= rows[1]["n"] >= rows[2]["n"]
    csv = avdb("sql", "SELECT name, split FROM takes ORDER BY name LIMIT 2", "--csv", "--db", db).stdout
    assert csv.splitlines()[0] == "name,split" and len(csv.splitlines()) == 3
    text = avdb("sql", "SELECT count(*) AS takes FROM takes", "--db", db).stdout
    assert "takes" in text and "15" in text and "(1 row)" in text
    before = json.loads(avdb("sql", "SELECT count(*) AS n FROM takes", "--json", "--db", db).stdout)
    r = avdb("sql", "DELETE FROM takes", "--db", db)
    assert r.returncode == 1 and r.stderr.startswith("error: avdb sql is read-only") and r.stderr.count("\n") == 1
    assert json.loads(avdb("sql", "SELECT count(*) AS n FROM takes", "--json", "--db", db).stdout) == before
    r = avdb("sql", "SELEC nonsense", "--db", db)
    assert r.returncode == 1 and "query failed" in r.stderr and "Traceback" not in r.stderr


def test_test_sentences_counts_the_sentences_held_out_in_all(tmp_path, demo_corpus):
    db = tmp_path / "s.duckdb"
    avdb("import", demo_corpus, "--db", db)
    as_imported = json.loads(avdb("info", "--json", "--db", db).stdout)["takes"]
    assert as_imported["test"] == 2                       # takes.tsv marks 2 test sentences (1 take each)
    same = json.loads(avdb("split", "--scheme", "paper", "--test-sentences", "2", "--json", "--db", db).stdout)
    assert same == {k: as_imported[k] for k in same}
    more = json.loads(avdb("split", "--scheme", "paper", "--test-sentences", "3", "--json", "--db", db).stdout)
    assert more["test"] == 2 + 3                           # one more sentence (3 repetitions) moved to test
    r = avdb("split", "--test-sentences", "99", "--db", db)
    assert r.returncode == 1 and "the store has 6 sentences, and at least one must keep training takes" in r.stderr


def test_report_without_runs_leaves_nothing_behind(imported, tmp_path):
    db, _ = imported
    r = avdb("report", "-o", tmp_path / "rep", "--db", db)
    assert r.returncode == 1 and "no synth runs" in r.stderr
    assert not (tmp_path / "rep").exists()


def test_remove_leaves_no_speaker_or_sentence(tmp_path, demo_corpus):
    db = tmp_path / "r.duckdb"
    avdb("import", demo_corpus, "--db", db)
    assert avdb("remove", "demo", "--yes", "--db", db).stdout.strip() == "removed session 'demo' (15 takes)"
    text = avdb("info", "--db", db).stdout
    assert "0 speakers, 0 sessions, 0 sentences" in text


def test_terminal_bar_draws_stages_and_import_reports_them(tmp_path, session_copy):
    from avdb.importer import import_path
    from avdb.progress import TerminalBar
    from avdb.store import init_store

    stream = io.StringIO()
    bar = TerminalBar(stream, min_interval_s=0.0)
    seen = []

    def progress(stage, done, total):
        seen.append((stage, done, total))
        bar(stage, done, total)

    with init_store(tmp_path / "p.duckdb") as store:
        import_path(store, session_copy(), progress=progress)
    bar.close()
    stages = list(dict.fromkeys(s for s, _, _ in seen))
    assert stages == ["reading copy", "featurizing copy", "writing copy"]
    assert ("reading copy", 0, 3) in seen and ("reading copy", 3, 3) in seen
    assert "[" + "#" * TerminalBar.WIDTH + "] 3/3" in stream.getvalue()
    assert stream.getvalue().count("\n") == 3               # one finished line per stage


def test_one_take_is_singular(tmp_path, session_copy):
    r = avdb("import", session_copy(takes=("neutral",), name="one"), "--db", tmp_path / "o.duckdb")
    assert r.returncode == 0 and "1 take," in r.stdout and "1 takes" not in r.stdout


def test_file_synthesis_names_backed_off_phones_and_source_takes(built_store, demo_corpus, tmp_path):
    from avdb.corpus.labels import Interval, read_textgrid, write_textgrid

    store, _ = built_store
    ph = read_textgrid(demo_corpus / "t001_r1.TextGrid").tier("phones")
    ph = [Interval(iv.start_s, iv.end_s, "XQ" if k == 3 else iv.label) for k, iv in enumerate(ph)]
    write_textgrid(tmp_path / "odd.TextGrid", {"phones": ph}, xmax=ph[-1].end_s)
    out = tmp_path / "odd.json"
    store.close()
    r = avdb("synth", demo_corpus / "t001_r1.wav", "--labels", tmp_path / "odd.TextGrid", "-o", out,
             "--db", store.path)
    assert r.returncode == 0, r.stderr
    assert "1 phone the corpus lacks (xq) synthesized by back-off" in r.stdout
    units = json.loads(out.read_text())["units"]
    with store.connect() as conn:
        train = {n for (n,) in conn.exec_driver_sql("SELECT name FROM takes WHERE split = 'train'")}
    assert units and all(u["source_take"] in train for u in units)


def test_evaluate_reports_its_stages(built_store):
    from avdb.evaluate.run import evaluate_run

    store, _ = built_store
    seen = []
    evaluate_run(store, "paper", progress=lambda stage, done, total: seen.append((stage, done, total)))
    assert [s for s, _, _ in seen] == ["training the baselines", "scoring the run and the baselines",
                                      "scoring the run and the baselines"]
    assert [d for _, d, _ in seen[1:]] == [0, 1]


def test_quick_commands_start_without_sqlalchemy(imported):
    """``info``, ``split`` and ``sql`` work on plain DuckDB (their 0.5 s cold budget, DESIGN §9)."""
    import subprocess
    import sys

    db, _ = imported
    code = f"""
import sys
from avdb.cli import main
for args in (["info", "--db", {str(db)!r}], ["split", "--scheme", "paper", "--db", {str(db)!r}],
             ["sql", "SELECT count(*) FROM takes", "--db", {str(db)!r}]):
    try:
        main(args)
    except SystemExit as exc:
        assert not exc.code, exc.code
print("sqlalchemy" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "False"
    assert "takes: train" in out.stdout
