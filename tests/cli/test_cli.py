"""The command line as a user runs it: real files, exit codes and messages (in-process through
``avdb.cli.main``; one smoke test starts a real process)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from avdb.cli import app
from tests.cli_runner import run_avdb as avdb


def test_a_real_process_starts_and_reports_a_wrong_option_in_one_line():
    r = subprocess.run([sys.executable, "-m", "avdb", "info", "--no-such-option"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and "No such option" in r.stderr and "Traceback" not in r.stderr


def test_every_command_has_help_with_an_example_and_a_whole_summary():
    import typer.main

    group = typer.main.get_command(app)
    top = avdb("--help").stdout
    for name, cmd in group.commands.items():
        assert cmd.help and "Example" in cmd.help, name
        r = avdb(name, "--help")
        assert r.returncode == 0 and "Example" in r.stdout, name
        assert "<" not in r.stdout.split("Options:")[-1], (name, "type names in angle brackets")
        summary = next(line for line in top.splitlines() if line.strip().startswith(name + " "))
        assert not summary.rstrip().endswith(("...", "(Eq.")), summary


def test_help_shows_the_defaults_of_numeric_options():
    out = avdb("synth", "--help").stdout
    assert "[default: 0.5]" in out and "[default: 30]" in out


def test_version():
    from importlib.metadata import version

    r = avdb("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"avdb {version('avdb')}"


def test_missing_store_is_one_clear_line(tmp_path):
    r = avdb("info", "--db", tmp_path / "none.duckdb")
    assert r.returncode == 1 and r.stderr.startswith("error: ") and "avdb init" in r.stderr
    assert "Traceback" not in r.stderr


def test_debug_shows_the_traceback(tmp_path):
    r = avdb("--debug", "info", "--db", tmp_path / "none.duckdb")
    assert r.returncode == 1 and "Traceback" in r.stderr


def test_full_cli_workflow(tmp_path, demo_corpus):
    db = tmp_path / "c.duckdb"
    assert avdb("init", "--db", db).returncode == 0
    r = avdb("import", demo_corpus, "--db", db)
    assert r.returncode == 0 and "imported session 'demo'" in r.stdout, r.stderr
    r = avdb("import", demo_corpus, "--db", db)
    assert "nothing to do" in r.stdout
    info = json.loads(avdb("info", "--json", "--db", db).stdout)
    assert info["takes"] == {"train": 8, "validation": 4, "test": 2, "none": 1, "total": 15}
    assert info["sessions"] == 1 and info["hours"] > 0 and info["phone_inventory"]["sil"] > 0
    r = avdb("split", "--scheme", "paper", "--set", "s001_r1=none", "--db", db, "--json")
    assert json.loads(r.stdout)["none"] == 2
    r = avdb("split", "--set", "nope=train", "--db", db)
    assert r.returncode == 1 and "no take named 'nope'" in r.stderr
    r = avdb("split", "--scheme", "paper", "--db", db)
    assert "train 8" in r.stdout and "none 1" in r.stdout      # back to the paper scheme
    for split in ("validation", "test"):
        r = avdb("synth", "--split", split, "--method", "paper", "--db", db, "--json")
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["takes"] == (4 if split == "validation" else 2)
    r = avdb("evaluate", "--json", "--db", db)
    ev = json.loads(r.stdout)
    assert ev["run"] == "paper" and set(ev["splits"]) == {"validation", "test"}
    assert set(ev["baselines"]) >= {"phone_mean", "frame_knn", "ridge_context"}
    assert "warnings" not in ev and "warning" not in r.stderr
    # a take moved into the test split after the run: its scores leave it out, and say so
    assert avdb("split", "--set", "s001_r2=test", "--db", db).returncode == 0
    r = avdb("evaluate", "--db", db)
    assert r.returncode == 0 and r.stderr.count("warning: ") == 1, r.stderr
    assert ("run 'paper' holds 2 of the test split's 3 takes, so its test scores leave 1 out — "
            "`avdb synth --split test --run paper --method paper` synthesizes them") in r.stderr
    assert "train 8, validation 4, test 2" in avdb("split", "--set", "s001_r2=train", "--db", db).stdout
    r = avdb("report", "-o", tmp_path / "rep", "--db", db)
    assert r.returncode == 0 and (tmp_path / "rep" / "index.html").exists()
    for suffix in ("fap", "csv", "json"):
        out = tmp_path / f"new.{suffix}"
        r = avdb("synth", demo_corpus / "t001_r1.wav", "--labels", demo_corpus / "t001_r1.TextGrid",
                 "-o", out, "--db", db)
        assert r.returncode == 0 and out.exists() and "0 phones the corpus lacks" in r.stdout, r.stderr
    from avdb.formats.fap import read_fap
    assert read_fap(tmp_path / "new.fap").values.shape[1] == 68
    r = avdb("synth", demo_corpus / "t001_r1.wav", "-o", tmp_path / "x.fap", "--db", db)
    assert r.returncode == 1 and "--labels" in r.stderr and "avdb train-aligner" in r.stderr
    r = avdb("synth", demo_corpus / "t001_r1.wav", "--labels", demo_corpus / "t001_r1.TextGrid", "-o",
             tmp_path / "x.txt", "--db", db)
    assert r.returncode == 1 and "must end in one of" in r.stderr and ".arkit.csv" in r.stderr
    r = avdb("remove", "demo", "--db", db)
    assert r.returncode == 1 and "--yes" in r.stderr
    r = avdb("remove", "demo", "--yes", "--db", db)
    assert r.returncode == 0 and "15 takes" in r.stdout
    assert json.loads(avdb("info", "--json", "--db", db).stdout)["takes"]["total"] == 0


def test_featurize_is_idempotent(tmp_path, session_copy):
    db = tmp_path / "f.duckdb"
    avdb("import", session_copy(), "--db", db)

    def dump():
        import duckdb
        c = duckdb.connect(str(db), read_only=True)
        try:
            return c.execute("SELECT sum(fap3), count(*), sum(c1) FROM fap_frames JOIN mfcc_frames USING (take_id, frame)").fetchone()
        finally:
            c.close()
    before = dump()
    r = avdb("featurize", "--db", db)
    assert r.returncode == 0 and "featurized session 'copy'" in r.stdout
    after = dump()
    assert after[1] == before[1] > 0
    assert after[0] == pytest.approx(before[0]) and after[2] == pytest.approx(before[2])


def test_env_var_names_the_store(tmp_path):
    import os
    env = {**os.environ, "AVDB_DB": str(tmp_path / "env.duckdb")}
    assert avdb("init", env=env).returncode == 0
    assert (tmp_path / "env.duckdb").exists()
