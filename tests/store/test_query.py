"""``avdb sql`` reads the store and nothing else (issue 29): DuckDB's own locks, one statement."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avdb.errors import AvdbError
from avdb.store.query import read_only_query
from tests.cli_runner import run_avdb as avdb


@pytest.fixture(scope="module")
def stores(tmp_path_factory, demo_corpus):
    """The store queried, another store beside it, a cache folder and a plain file to protect."""
    import duckdb

    root = tmp_path_factory.mktemp("sql")
    db = root / "c.duckdb"
    assert avdb("import", demo_corpus, "--db", db).returncode == 0
    other = root / "other.duckdb"
    con = duckdb.connect(str(other))
    con.execute("CREATE TABLE takes AS SELECT range AS id FROM range(5)")
    con.close()
    (root / "c.duckdb.cache").mkdir()
    (root / "notes.txt").write_text("keep me\n")
    return root, db, other


def snapshot(root: Path) -> dict[str, str]:
    """Every path under ``root`` with a hash of its bytes (folders as 'dir')."""
    out = {}
    for p in sorted(root.rglob("*")):
        out[str(p.relative_to(root))] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


PROBES = [
    "COPY (SELECT 'x') TO '{other}' (FORMAT csv)",
    "COPY takes TO '{root}/leak.csv'",
    "ATTACH '{other}' AS o (READ_WRITE)",
    "ATTACH '{other}' AS o (READ_WRITE); DELETE FROM o.takes",
    "EXPORT DATABASE '{root}/exported'",
    "EXPORT DATABASE '{db}.cache/x'",
    "SELECT * FROM read_csv('/etc/passwd')",
    "SELECT * FROM read_text('/etc/passwd')",
    "SELECT * FROM read_blob('{root}/notes.txt')",
    "SELECT * FROM glob('/etc/*')",
    "INSTALL httpfs",
    "LOAD httpfs",
    "SET enable_external_access = true",
    "RESET enable_external_access",
    "SELECT 1; SELECT 2",
    "DELETE FROM takes",
    "",
    ";",
    "   ;  ;",
]


@pytest.mark.parametrize("probe", PROBES)
def test_every_probe_is_refused_in_one_line_and_touches_nothing(stores, probe):
    root, db, other = stores
    before = snapshot(root)
    r = avdb("sql", probe.format(root=root, db=db, other=other), "--db", db)
    assert r.returncode == 1, r.stdout
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert snapshot(root) == before
    assert not Path("/tmp/leak.csv").exists()


def test_one_statement_counted_by_the_parser(stores):
    root, db, _ = stores
    assert read_only_query(db, "SELECT ';' AS s") == (["s"], [(";",)])
    assert read_only_query(db, "SELECT count(*) AS n FROM takes;")[0] == ["n"]
    with pytest.raises(AvdbError, match="one statement; the query holds 2"):
        read_only_query(db, "SELECT 1; SELECT 2")
    with pytest.raises(AvdbError, match="empty"):
        read_only_query(db, " ; ")


def test_settings_cannot_be_loosened(stores):
    _, db, _ = stores
    cols, rows = read_only_query(db, "SELECT value FROM duckdb_settings() WHERE name = 'enable_external_access'")
    assert rows == [("false",)]


# Statements built from the probe's classes with arbitrary separators, comments and case.
VERBS = st.sampled_from([
    "COPY takes TO '{p}'", "COPY (SELECT 1) TO '{p}' (FORMAT parquet)", "ATTACH '{p}' AS z",
    "EXPORT DATABASE '{p}'", "SELECT * FROM read_csv_auto('{p}')", "SELECT * FROM read_parquet('{p}')",
    "SELECT * FROM glob('{p}')", "SELECT content FROM read_text('{p}')", "CREATE TABLE t AS SELECT 1",
    "INSERT INTO takes (id) VALUES (999)", "DROP TABLE takes", "SELECT count(*) FROM takes",
    "SET autoload_known_extensions = true", "INSTALL json", "CHECKPOINT", "VACUUM"])
TARGETS = st.sampled_from(["{root}/new.duckdb", "{other}", "{root}/notes.txt", "{db}.cache/f", "{root}/*",
                           "/etc/hostname", "{root}/sub/deep.csv"])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(verbs=st.lists(VERBS, min_size=1, max_size=3), target=TARGETS,
       sep=st.sampled_from([";", ";\n", " ; -- c\n", ";/* x */"]), upper=st.booleans())
def test_fuzzed_statements_read_only_the_store(stores, verbs, target, sep, upper):
    root, db, other = stores
    before = snapshot(root)
    p = target.format(root=root, db=db, other=other)
    sql = sep.join(v.format(p=p) for v in verbs)
    sql = sql.upper() if upper else sql
    try:
        cols, rows = read_only_query(db, sql)
    except AvdbError as exc:
        assert "\n" not in str(exc)
    else:                                      # only a read of the store (or a no-op) may succeed
        assert len(verbs) == 1 and verbs[0].upper().split(" (")[0] in ("SELECT COUNT(*) FROM TAKES", "CHECKPOINT",
                                                                      "VACUUM")
        assert not rows or rows[0][0] is None or rows[0][0] > 0
    assert snapshot(root) == before
    assert not os.path.exists(os.path.join(root, "sub"))
