"""Issue 19: every bad input found by the adversarial probe ends in exit 1 and one line on stderr,
without a traceback or a hang, and the store's tables are left exactly as they were.

The CLI runs in-process through ``avdb.cli.main`` (``tests/cli_runner.py``): an
:class:`AvdbError` becomes ``error: <message>`` and exit 1; any other exception prints its
traceback to stderr, which fails these tests.
"""

from __future__ import annotations

import os
import re
import shutil
import struct

import numpy as np
import pytest

from tests.cli_runner import run_avdb


def cli(*args) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``avdb ARGS`` run in-process through ``avdb.cli.main``."""
    r = run_avdb(*args)
    return r.returncode, r.stdout, r.stderr


def counts(db) -> dict[str, int]:
    from avdb.store import open_store
    from avdb.store.corpus_io import table_counts

    s = open_store(db)
    try:
        with s.connect() as conn:
            c = table_counts(conn)
    finally:
        s.close()
    c.pop("imports")
    return c


@pytest.fixture(scope="module")
def base_store(tmp_path_factory, demo_corpus):
    """A store holding one small session ('base'), copied for each case."""
    from avdb.importer import import_path
    from avdb.store import init_store

    root = tmp_path_factory.mktemp("base")
    folder = root / "base"
    folder.mkdir()
    toml = (demo_corpus / "session.toml").read_text(encoding="utf-8")
    (folder / "session.toml").write_text(toml.replace('name = "demo"', 'name = "base"'), encoding="utf-8")
    for t in ("neutral", "s002_r1"):
        for p in demo_corpus.glob(f"{t}.*"):
            shutil.copy(p, folder / p.name)
    s = init_store(root / "base.duckdb")
    import_path(s, folder)
    s.close()
    return root / "base.duckdb"


@pytest.fixture
def db(tmp_path, base_store):
    dest = tmp_path / "store.duckdb"
    shutil.copy(base_store, dest)
    return dest


# --- breakers: each breaks a fresh copy of three demo takes (folder f) -------------------------

def toml_set(f, line, drop=None):
    path = f / "session.toml"
    text = path.read_text(encoding="utf-8")
    if drop:
        text = re.sub(rf"(?m)^{drop} = .*\n", "", text)
    head, sep, rest = text.partition("[markers]")
    path.write_text(head.rstrip("\n") + "\n" + line + "\n\n" + sep + rest, encoding="utf-8")


def toml_fapu(f, value):
    path = f / "session.toml"
    path.write_text(path.read_text(encoding="utf-8") + f"\n[fapu]\nMNS0 = {value}\n", encoding="utf-8")


TSV = "take\tsentence\trepetition\ttext\tsplit\nneutral\t\t\t\tnone\ns001_r1\ts001\t{rep}\thello é\ttrain\n"


def takes_tsv(f, data: bytes):
    (f / "takes.tsv").write_bytes(data)


def trc_header(f, key, value):
    path = f / "s001_r1.trc"
    lines = path.read_text(encoding="utf-8").split("\n")
    keys, vals = lines[1].split("\t"), lines[2].split("\t")
    vals[keys.index(key)] = value
    lines[2] = "\t".join(vals)
    path.write_text("\n".join(lines), encoding="utf-8")


def trc_poke(f, value):
    from avdb.corpus.mocap import Markers, read_trc, write_trc

    m = read_trc(f / "s001_r1.trc")
    xyz = m.xyz.copy()
    xyz[40, m.index("CHIN"), 1] = value
    path = f / "s001_r1.trc"
    write_trc(path, Markers(m.labels, m.rate, xyz))
    if value == 1e308:      # write_trc prints %.4f; put the exact text back
        assert "1e308" not in path.read_text()


def trc_long(f, factor):
    from avdb.corpus.mocap import Markers, read_trc, write_trc

    m = read_trc(f / "s001_r1.trc")
    write_trc(f / "s001_r1.trc", Markers(m.labels, m.rate, np.concatenate([m.xyz] * factor)))


def wav_rewrite(f, fn, subtype=None):
    import soundfile as sf

    y, sr = sf.read(f / "s001_r1.wav", dtype="float64")
    y, sr = fn(y, sr)
    sf.write(f / "s001_r1.wav", y, sr, subtype=subtype)


def wav_header_rate(f, rate):
    path = f / "s001_r1.wav"
    b = bytearray(path.read_bytes())
    k = b.index(b"fmt ") + 8
    b[k + 4:k + 8] = struct.pack("<I", rate)
    b[k + 8:k + 12] = struct.pack("<I", rate * 2)
    path.write_bytes(bytes(b))


def wav_ten_hours(f):
    """A (sparse) 10-hour 16 kHz WAV: the header is read, the samples never are."""
    sr, n = 16000, 16000 * 36000
    path = f / "s001_r1.wav"
    with open(path, "wb") as fh:
        fh.write(b"RIFF" + struct.pack("<I", 36 + 2 * n) + b"WAVEfmt " + struct.pack("<IHHIIHH", 16, 1, 1, sr, 2 * sr, 2, 16)
                 + b"data" + struct.pack("<I", 2 * n))
        fh.truncate(44 + 2 * n)


def wav_truncate(f, keep):
    path = f / "s001_r1.wav"
    b = path.read_bytes()
    path.write_bytes(b[: int(len(b) * keep)])


def relink(path, target):
    path.unlink()
    os.symlink(target, path)


def fifo(path):
    path.unlink()
    os.mkfifo(path)


def tg_edit(f, old, new):
    path = f / "s001_r1.TextGrid"
    text = path.read_text(encoding="utf-8")
    assert old in text
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


def tg_negative(f):
    """The grid, its tiers and their first intervals start at −0.2 s."""
    path = f / "s001_r1.TextGrid"
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"(?m)^(\s*)xmin = 0(\.0+)?$", r"\1xmin = -0.2", text)
    path.write_text(text, encoding="utf-8")


def tg_huge(f, n):
    """A short-form TextGrid of ``n`` 5 µs intervals (the probe's 1e6-interval file)."""
    t = np.arange(n + 1) * 5e-6
    parts = ['File type = "ooTextFile short"', '"TextGrid"', "", "0", f"{t[-1]:.6f}", "<exists>", "1",
             '"IntervalTier"', '"phones"', "0", f"{t[-1]:.6f}", str(n)]
    body = "\n".join(f"{a:.6f}\n{b:.6f}\n\"a\"" for a, b in zip(t[:-1], t[1:]))
    (f / "s001_r1.TextGrid").write_text("\n".join(parts) + "\n" + body + "\n", encoding="utf-8")


def hprc_no_struct(f):
    import scipy.io

    mat = f.parent / "hprc"
    mat.mkdir()
    scipy.io.savemat(mat / "M01_B01_S01_R01_N.mat", {"data": np.zeros((3, 3))})
    return ["import", mat, "--format", "hprc"]


CASES = {
    # tracebacks before
    "takes.tsv Latin-1": (lambda f: takes_tsv(f, TSV.format(rep=1).encode("latin-1")), r"takes.tsv \(line 3\): .*not UTF-8"),
    "takes.tsv empty": (lambda f: takes_tsv(f, b""), r"takes.tsv: takes.tsv is empty"),
    "takes.tsv blank": (lambda f: takes_tsv(f, b"\n   \n\t\n"), r"takes.tsv: takes.tsv is empty"),
    "head = 5": (lambda f: toml_set(f, "head = 5", drop="head"), r"head = 5 is not a list"),
    'max_gap = "ten"': (lambda f: toml_set(f, 'max_gap = "ten"'), r"max_gap = 'ten' is not a whole number"),
    "max_gap = nan": (lambda f: toml_set(f, "max_gap = nan"), r"max_gap = nan is not a whole number"),
    "max_gap = inf": (lambda f: toml_set(f, "max_gap = inf"), r"max_gap = inf is not a whole number"),
    "max_gap = [1]": (lambda f: toml_set(f, "max_gap = [1]"), r"max_gap = \[1\] is not a whole number"),
    '[fapu] MNS0 = "abc"': (lambda f: toml_fapu(f, '"abc"'), r"\[fapu\] MNS0 = 'abc' is not a distance"),
    "fapu = [1, 2]": (lambda f: toml_set(f, "fapu = [1, 2]"), r"fapu = \[1, 2\] is not a table"),
    "TRC DataRate 0": (lambda f: trc_header(f, "DataRate", "0"), r"s001_r1.trc: DataRate 0.0 is not a frame rate"),
    "TRC DataRate NaN": (lambda f: trc_header(f, "DataRate", "NaN"), r"s001_r1.trc: DataRate nan is not a frame rate"),
    "repetition overflows INT32": (lambda f: takes_tsv(f, TSV.format(rep=2**40).encode()), r"repetition '1099511627776' is not a whole number in 1"),
    "float WAV scaled to 1e30": (lambda f: wav_rewrite(f, lambda y, sr: (y * 1e30, sr), "DOUBLE"), r"s001_r1.wav: audio samples reach \d(\.\d+)?e\+(29|30); full scale is 1"),
    "WAV header claims 1 Hz": (lambda f: wav_header_rate(f, 1), r"s001_r1.wav: sample rate 1 Hz is outside"),
    ".trc symlinked to /dev/zero": (lambda f: relink(f / "s001_r1.trc", "/dev/zero"), r"s001_r1.trc: is a device, not a regular file"),
    "HPRC .mat without the struct": (hprc_no_struct, r"M01_B01_S01_R01_N.mat: variable 'data' is not an HPRC struct array"),
    # hangs before
    "TextGrid is a FIFO": (lambda f: fifo(f / "s001_r1.TextGrid"), r"s001_r1.TextGrid: is a FIFO, not a regular file"),
    "session.toml is a FIFO": (lambda f: fifo(f / "session.toml"), r"session.toml: is a FIFO, not a regular file"),
    "TextGrid symlinked to /dev/zero": (lambda f: relink(f / "s001_r1.TextGrid", "/dev/zero"), r"s001_r1.TextGrid: is a device"),
    # accepted but wrong before
    "[fapu] MNS0 = 0": (lambda f: toml_fapu(f, "0"), r"\[fapu\] MNS0 = 0 is not a distance in \(0, 10000\]"),
    "[fapu] MNS0 = -30": (lambda f: toml_fapu(f, "-30.0"), r"\[fapu\] MNS0 = -30.0 is not a distance"),
    "[fapu] MNS0 = nan": (lambda f: toml_fapu(f, "nan"), r"\[fapu\] MNS0 = nan is not a distance"),
    "TextGrid time below 0": (tg_negative, r"s001_r1.TextGrid \(tier 'phones', interval 1 .*\): time -0.2 s is not a finite time ≥ 0"),
    "TRC coordinate 1e308": (lambda f: trc_poke(f, 1e308), r"s001_r1.trc \(marker 'CHIN', frame 41, axis y\): marker coordinate 1e\+308 mm is out of range"),
    'units = "furlongs"': (lambda f: toml_set(f, 'units = "furlongs"', drop="units"), r"units = 'furlongs' is not a length unit"),
    'format = "xrmb"': (lambda f: toml_set(f, 'format = "xrmb"'), r"format = 'xrmb': a session folder is format \"session\""),
    "mocap 10x longer than the audio": (lambda f: trc_long(f, 10), r"s001_r1.trc: mocap \(.*\) runs .* s past the audio"),
    "TextGrid of 1e6 intervals": (lambda f: tg_huge(f, 1_000_000), r"s001_r1.TextGrid: TextGrid is .* MiB, over the limit of 16.0 MiB"),
    "head list of 1001 entries": (lambda f: toml_set(f, "head = [" + ", ".join(['"H"'] * 1001) + "]", drop="head"), r"head lists 1001 markers; the limit is 1000"),
    "head list of 999,999 entries": (lambda f: toml_set(f, "head = [" + ", ".join(['"H"'] * 999_999) + "]", drop="head"), r"session.toml: session.toml is 4.8 MiB, over the limit of 1.0 MiB — it holds settings only"),
    "TextGrid interval outside its tier": (lambda f: tg_edit(f, "xmin = 0.000000", "xmin = -0.200000"), r"s001_r1.TextGrid: an interval or tier lies outside"),
    "10-hour WAV": (wav_ten_hours, r"s001_r1.wav: audio is 36000 s long; the limit for one take is 1800 s"),
    # found by the long fuzz run: no FDP mapped made FAP arrays of 0 rows, a DuckDB error in the write
    "session.toml without [markers]": (lambda f: (f / "session.toml").write_text('speaker = "demo"\n') and None, r"\[markers\] maps none of the FDPs"),
    # messages name the right file
    "truncated WAV": (lambda f: wav_truncate(f, 0.5), r"s001_r1.wav: audio \(.* s\) is shorter than its labels \(ending at .* in s001_r1.TextGrid\)"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_import_is_one_line_exit_1_and_store_unchanged(case, session_copy, db):
    folder = session_copy()
    breaker, message = CASES[case]
    before = counts(db)
    args = breaker(folder) or ["import", folder]
    code, out, err = cli(*args, "--db", db)
    assert code == 1, (out, err)
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err + out
    assert re.search(message, err), err
    assert counts(db) == before


def test_ctrl_c_in_the_middle_of_an_import_says_so_exits_130_and_leaves_the_store_as_it_was(session_copy, db,
                                                                                            monkeypatch):
    """Interrupted while its session is being written (inside the transaction): one line, the shell's
    status of a command stopped by Ctrl-C, nothing written. (It exited 0 with nothing said.)"""
    import avdb.importer

    def ctrl_c(conn):
        raise KeyboardInterrupt

    folder = session_copy()
    (folder / "takes.tsv").write_bytes(TSV.format(rep=1).encode("utf-8"))
    before = counts(db)
    monkeypatch.setattr(avdb.importer, "refresh_calibration", ctrl_c)
    code, out, err = cli("import", folder, "--db", db)
    assert (code, err) == (130, "avdb: interrupted\n"), (code, out, err)
    assert counts(db) == before


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _running(pid: int) -> bool:
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="lists processes through Linux's /proc")
@pytest.mark.parametrize("stop", ["Ctrl-C", "SIGTERM", "kill -9"])
def test_an_import_stopped_while_its_worker_processes_read_ends_them_and_leaves_the_store(stop, tmp_path,
                                                                                           demo_corpus, db):
    """A session big enough to be read by worker processes, stopped as a terminal's Ctrl-C does (SIGINT
    to the whole process group), as ``timeout`` or a service manager does (SIGTERM to avdb alone), or
    killed outright: one line and the shell's status where avdb can answer, no process left behind,
    the store as it was. (Ctrl-C hung for good, the workers blocked on a full result pipe; SIGTERM
    killed avdb with nothing said and left its workers running, holding the caller's pipes open, as
    ``kill -9`` did.)"""
    import signal
    import subprocess
    import sys
    import time

    from avdb.corpus.session import PARALLEL_TAKES

    folder = tmp_path / "big"
    folder.mkdir()
    toml = (demo_corpus / "session.toml").read_text(encoding="utf-8")
    (folder / "session.toml").write_text(toml.replace('name = "demo"', 'name = "big"'), encoding="utf-8")
    header, *rows = (demo_corpus / "takes.tsv").read_text(encoding="utf-8").splitlines()
    copies = -(-6 * PARALLEL_TAKES // len(rows))         # several times the takes that start the workers
    lines = [header]
    for row in rows:
        take = row.split("\t")[0]
        for k in range(copies):
            name = take if take == "neutral" and k == 0 else f"{take}_c{k}"
            if take == "neutral" and k:
                continue
            for p in demo_corpus.glob(f"{take}.*"):
                shutil.copy(p, folder / (name + p.name[len(take):]))
            lines.append("\t".join([name, *row.split("\t")[1:]]))
    (folder / "takes.tsv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    before = counts(db)
    proc = subprocess.Popen([sys.executable, "-m", "avdb", "import", str(folder), "--db", str(db)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:      # until the reader workers run
            below = _descendants(proc.pid)
            if any(_descendants(c) for c in below):
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the import ended before its workers started"
        below = _descendants(proc.pid)
        if stop == "Ctrl-C":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM if stop == "SIGTERM" else signal.SIGKILL)
        out, err = proc.communicate(timeout=60)          # (the workers held its pipes open: this never returned)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    status, line = {"Ctrl-C": (130, "avdb: interrupted\n"), "SIGTERM": (143, "avdb: stopped by SIGTERM\n"),
                    "kill -9": (-signal.SIGKILL, None)}[stop]
    said = err.decode() if line is not None else None     # (killed: Python's resource tracker may note what it freed)
    assert (proc.returncode, said) == (status, line), (proc.returncode, out.decode(), err.decode())
    deadline = time.monotonic() + 10
    while any(_running(c) for c in below) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [c for c in below if _running(c)], "worker processes outlived the import"
    assert counts(db) == before


def test_the_unbroken_copy_imports(session_copy, db):
    """The cases above fail because of what they break, not because the copy was bad."""
    folder = session_copy()
    (folder / "takes.tsv").write_bytes(TSV.format(rep=1).encode("utf-8"))
    before = counts(db)
    code, out, err = cli("import", folder, "--db", db)
    assert code == 0 and "imported session 'copy': 3 takes" in out, err
    assert counts(db)["takes"] == before["takes"] + 3


def test_takes_tsv_in_utf16_with_bom_imports_like_utf8(session_copy, db, tmp_path):
    """Excel's "Unicode text" (UTF-16 with a BOM) was a traceback; it now reads as intended."""
    folder = session_copy()
    (folder / "takes.tsv").write_bytes(TSV.format(rep=1).encode("utf-16"))
    code, out, err = cli("import", folder, "--db", db)
    assert code == 0, err
    code, out, _ = cli("info", "--json", "--db", db)
    assert '"train": 1' in out and '"sentences": 1' in out    # split and sentence of s001_r1, from takes.tsv


# --- the store ---------------------------------------------------------------------------------

def _damage(db):
    b = bytearray(db.read_bytes())
    for k in range(4096, len(b), 4096):     # one flipped byte in every block past the header
        b[k + 100] ^= 0xFF
    db.write_bytes(bytes(b))


STORE_CASES = {
    "corrupt store": (_damage, r"the store file is damaged \(.*\) — restore it from your backup"),
    "truncated store": (lambda db: db.write_bytes(db.read_bytes()[: db.stat().st_size // 3]),
                        r"the store file is damaged \(.*\) — restore it from your backup"),
}


@pytest.mark.parametrize("command", ["import", "info", "init"])
@pytest.mark.parametrize("case", list(STORE_CASES))
def test_damaged_store_is_named_damaged_not_busy(case, command, db, session_copy):
    STORE_CASES[case][0](db)
    before = db.read_bytes()
    args = {"import": ["import", session_copy()], "info": ["info"], "init": ["init"]}[command]
    code, out, err = cli(*args, "--db", db)
    assert code == 1 and err.count("\n") == 1 and "in use by another process" not in err, err
    assert re.search(STORE_CASES[case][1], err) and str(db) in err, err
    assert db.read_bytes() == before


@pytest.mark.parametrize("command", ["import", "init"])
def test_newer_store_is_refused_by_import_and_init(command, db, session_copy):
    from avdb.store import open_store
    from avdb.store.schema import SCHEMA_VERSION

    s = open_store(db)
    with s.begin() as conn:
        conn.exec_driver_sql(f"INSERT INTO schema_version VALUES ({SCHEMA_VERSION + 1}, 'future', now())")
    s.close()
    before = db.read_bytes()
    args = ["import", session_copy()] if command == "import" else ["init"]
    code, _, err = cli(*args, "--db", db)
    assert code == 1 and f"store schema version {SCHEMA_VERSION + 1} is newer than this avdb" in err, err
    assert db.read_bytes() == before


def test_foreign_duckdb_file_is_refused_unless_empty(tmp_path, session_copy):
    import duckdb

    foreign = tmp_path / "theirs.duckdb"
    con = duckdb.connect(str(foreign))
    con.execute("CREATE TABLE measurements (x INTEGER)")
    con.execute("INSERT INTO measurements VALUES (1), (2)")
    con.close()
    for args in (["init"], ["import", session_copy()]):
        code, _, err = cli(*args, "--db", foreign)
        assert code == 1 and "not an avdb store (it holds measurements)" in err, err
    con = duckdb.connect(str(foreign))
    assert [r[0] for r in con.execute("SHOW TABLES").fetchall()] == ["measurements"]
    con.close()
    empty = tmp_path / "empty.duckdb"
    duckdb.connect(str(empty)).close()
    code, out, err = cli("init", "--db", empty)
    assert code == 0 and "store ready" in out, err


# --- synth and report outputs ------------------------------------------------------------------

@pytest.fixture(scope="module")
def synth_store(tmp_path_factory, built_store):
    store, _ = built_store
    with store.connect() as conn:
        conn.exec_driver_sql("CHECKPOINT")
    dest = tmp_path_factory.mktemp("synth") / "built.duckdb"
    shutil.copy(store.path, dest)
    return dest


def test_synth_into_a_missing_folder_fails_before_computing(synth_store, demo_corpus, tmp_path):
    before = counts(synth_store)
    code, _, err = cli("synth", demo_corpus / "t001_r1.wav", "--labels", demo_corpus / "t001_r1.TextGrid",
                       "-o", tmp_path / "missing" / "dir" / "out.fap", "--db", synth_store)
    assert code == 1 and "the folder" in err and "does not exist" in err and err.count("\n") == 1, err
    assert counts(synth_store) == before


@pytest.mark.parametrize("audio, message", [("nothere.wav", "nothere.wav: no such file"),
                                            ("FOLDER", ": is a folder, not a file")])
def test_synth_names_a_missing_file_or_a_folder(audio, message, synth_store, demo_corpus, tmp_path):
    audio = demo_corpus if audio == "FOLDER" else tmp_path / audio
    code, _, err = cli("synth", audio, "--labels", demo_corpus / "t001_r1.TextGrid", "-o", tmp_path / "o.fap",
                       "--db", synth_store)
    assert code == 1 and message in err and "System error" not in err and err.count("\n") == 1, err


def _report_onto_file(tmp):
    (tmp / "r").write_text("x")
    return tmp / "r", r"r: exists and is not a folder"


def _report_audio_file(tmp):
    (tmp / "r").mkdir()
    (tmp / "r" / "audio").write_text("x")
    return tmp / "r", r"audio: exists and is not a folder"


def _report_link_out(tmp):
    (tmp / "r").mkdir()
    os.symlink(tmp / "outside.html", tmp / "r" / "index.html")
    return tmp / "r", r"index.html: is a link that leads outside the report folder"


@pytest.mark.parametrize("make", [_report_onto_file, _report_audio_file, _report_link_out])
def test_report_output_problems_are_one_line(make, synth_store, tmp_path):
    out, message = make(tmp_path)
    before = counts(synth_store)
    code, _, err = cli("report", "-o", out, "--db", synth_store)
    assert code == 1 and re.search(message, err) and err.count("\n") == 1, err
    assert not (tmp_path / "outside.html").exists()
    assert counts(synth_store) == before


@pytest.mark.parametrize("command", ["demo", "bench"])
@pytest.mark.parametrize("where", ["a file", "below a file"])
def test_demo_and_bench_into_a_file_are_one_line_before_any_work(command, where, tmp_path):
    """``--out`` naming a file, or a folder below one, was a NotADirectoryError traceback after the
    command had started generating; now one line naming it, and nothing made."""
    (tmp_path / "taken").write_text("keep me", encoding="utf-8")
    out = tmp_path / "taken" if where == "a file" else tmp_path / "taken" / "demo"
    code, _, err = cli(command, "--out", out)
    why = "exists and is not a folder" if where == "a file" else "cannot create the folder"
    assert code == 1 and err.startswith(f"error: {out}: {why}") and err.count("\n") == 1, err
    assert (tmp_path / "taken").read_text(encoding="utf-8") == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


@pytest.mark.parametrize("options, named", [(["-o", "OUT"], "-o"), (["--fps", "30", "--workers", "2"], "--fps, --workers"),
                                            (["--format", "csv"], "--format")])
def test_synth_of_a_split_refuses_the_options_it_would_ignore(options, named, synth_store, tmp_path):
    """``synth --split`` stores a run and writes no file: ``-o`` and the file options were silently
    ignored (a user waited for files that never came). Now one line that names them and says how to
    write the run's takes, and no run is stored."""
    before = counts(synth_store)
    args = [str(tmp_path / "out") if a == "OUT" else a for a in options]
    code, _, err = cli("synth", "--split", "test", "--run", "unwritten", *args, "--db", synth_store)
    assert code == 1 and err.count("\n") == 1, err
    assert f"so {named} would do nothing" in err and "avdb export --run unwritten -o" in err, err
    assert counts(synth_store) == before and not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["stream", "align", "synth"])
@pytest.mark.parametrize("onto", ["the store", "the recording"])
def test_an_output_that_is_an_input_is_refused_and_the_input_kept(command, onto, synth_store, demo_corpus, tmp_path):
    """``stream --to jsonl:`` and ``align -o`` wrote over any file: the store (its next open said
    "not a DuckDB store file") or the recording being read. Each output that is the store or the
    input is now one line naming it, and both files stay byte for byte."""
    db, wav = tmp_path / "mine.duckdb", tmp_path / "take.wav"
    shutil.copy(synth_store, db)
    shutil.copy(demo_corpus / "t001_r1.wav", wav)
    before = {p: p.read_bytes() for p in (db, wav)}
    target = db if onto == "the store" else wav
    if command == "align" and onto == "the recording":      # align writes TextGrids only: a TextGrid it reads
        target = tmp_path / "take.TextGrid"                # is the store's or the recording's name with
        os.link(wav, target)                               # that suffix, so the same file under it
    args = {"stream": ["stream", wav, "--to", f"jsonl:{target}", "--no-pace"],
            "align": ["align", wav, "--text", "the", "-o", target],
            "synth": ["synth", wav, "--labels", demo_corpus / "t001_r1.TextGrid", "-o", target]}[command]
    code, _, err = cli(*args, "--db", db)
    assert code == 1 and err.count("\n") == 1, err
    if command == "align" and onto == "the store":
        assert "unknown output type '.duckdb' — use a .TextGrid file name" in err, err
    elif command == "synth":
        assert "the file name must end in one of" in err, err        # (its suffixes are never a store's or a WAV's)
    else:
        assert f"is {onto} this command reads" in err and "writing it would destroy it" in err, err
    assert {p: p.read_bytes() for p in (db, wav)} == before


def test_a_take_listed_twice_in_takes_tsv_is_named_with_both_lines(session_copy, db):
    """The second row of a take silently replaced the first (sentence, repetition, split and all)."""
    folder = session_copy()
    (folder / "takes.tsv").write_bytes((TSV.format(rep=1) + "s001_r1\ts002\t7\tsomething else\ttest\n").encode())
    before = counts(db)
    code, _, err = cli("import", folder, "--db", db)
    assert code == 1 and err.count("\n") == 1, err
    assert "takes.tsv" in err and "take 's001_r1' has a row already, on line 3" in err and "keep one row per take" in err
    assert counts(db) == before


def test_an_import_of_several_sessions_names_the_ones_it_did_not_try(session_copy, db):
    """The first session that fails ends the command; those after it were never mentioned."""
    broken, later = session_copy(name="broken"), session_copy(name="later")
    (broken / "takes.tsv").write_bytes((TSV.format(rep=1) + "s001_r1\ts001\t1\tagain\ttrain\n").encode())
    (later / "takes.tsv").write_bytes(TSV.format(rep=1).encode())
    before = counts(db)
    code, _, err = cli("import", broken, later, "--db", db)
    lines = err.splitlines()
    assert code == 1 and len(lines) == 2, err
    assert lines[0].startswith(f"not tried: {later} — after the session that failed") and "broken" in lines[1]
    assert counts(db) == before


def test_a_split_that_would_leave_nothing_to_train_on_is_refused(synth_store, tmp_path):
    """--test-sentences equal to the store's sentences was accepted (train 0), and evaluate then
    died of a singular matrix in the baselines; both are one line now."""
    db = tmp_path / "s.duckdb"
    shutil.copy(synth_store, db)
    code, out, _ = cli("info", "--json", "--db", db)
    n = __import__("json").loads(out)["sentences"]
    before = counts(db)
    code, _, err = cli("split", "--test-sentences", n, "--db", db)
    assert code == 1 and f"the store has {n} sentences, and at least one must keep training takes" in err, err
    assert counts(db) == before
    import duckdb

    con = duckdb.connect(str(db))
    con.execute("UPDATE takes SET split = 'test' WHERE split = 'train'")     # (as a hand-edited takes.tsv would)
    con.close()
    code, _, err = cli("evaluate", "--db", db)
    assert code == 1 and err.count("\n") == 1 and "no training units" in err and "Traceback" not in err, err


@pytest.mark.parametrize("args, says", [
    (["featurize", "--take", "nope", "--take", "s001_r1"], "--take nope: no such take in the store"),
    (["synth", "--split", "train"], "--split 'train': use validation or test"),
    (["synth", "--split", "test", "--run", ""], "--run '': give the run a name"),
    (["synth", "--split", "test", "--aligner", "psychic"], "--aligner 'psychic': use one of"),
    # a baseline's name: its scores sat beside the baseline's own under one column name
    (["synth", "--split", "test", "--run", "phone_mean"], "--run phone_mean: that is the name of a baseline"),
    # --method without --sweep or --labels was ignored (the avdb run was scored)
    (["evaluate", "--method", "paper"], "--method paper: goes with --sweep or --labels"),
    # an unknown split was reported as "in split nonsense"; an unknown session as "no reference matches"
    (["evaluate", "--labels", "--split", "nonsense"], "--split 'nonsense': use one of train, validation, test, none"),
    (["evaluate", "--labels", "--reference", ".", "--session", "nope"], "--session nope: no such session; there are:"),
    # a lever outside its range, an empty value, a fraction for a count: scored, dropped, "must be numbers"
    (["evaluate", "--sweep", "guide_blend=0.5,2"], "guide_blend=2.0 must be between 0 and 1"),
    (["evaluate", "--sweep", "lead_ms=-1000"], "lead_ms=-1000.0 must be between -200 and 200"),
    (["evaluate", "--sweep", "alpha=0,,1"], "--sweep 'alpha=0,,1': value 2 is empty"),
    (["evaluate", "--sweep", "candidates=1.5"], "values must be whole numbers"),
    (["evaluate", "--sweep", "guide_weight=inf"], "guide_weight=inf must be a finite number ≥ 0"),
    (["evaluate", "--labels", "--reference", ".", "--method", "paper"], "--labels --reference scores the store's own"),
    # named by the option the user typed (they said "candidates and prefilter must be …", "alpha=2.0 …")
    (["synth", "--split", "test", "--candidates", "0"], "--candidates 0: must be at least 1 (the units kept"),
    (["synth", "--split", "test", "--alpha", "2"], "--alpha 2.0: must be between 0 and 1 (0: the join cost"),
])
def test_options_that_did_nothing_or_the_wrong_thing_are_one_line(args, says, synth_store):
    """Each of these exited 0: featurize of an unknown take ("no sessions to featurize"), a synthesis
    of the training takes (which are the units), a run named "" (which became the method's run)."""
    before = counts(synth_store)
    code, _, err = cli(*args, "--db", synth_store)
    assert code == 1 and err.count("\n") == 1 and says in err, err
    assert counts(synth_store) == before


def test_synth_into_a_run_of_tune_or_a_sweep_is_refused(synth_store, tmp_path):
    """`synth --split test --run tune` turned avdb tune's run into a user run and dropped its
    validation takes (the report's run list lost it)."""
    from avdb.store import open_store, runs_io

    db = tmp_path / "s.duckdb"
    shutil.copy(synth_store, db)
    store = open_store(db)
    with store.begin() as conn:
        runs_io.create_run(conn, "tune", "validation", "{}", kind="tune")
    store.close()
    before = counts(db)
    code, _, err = cli("synth", "--split", "test", "--run", "tune", "--db", db)
    assert code == 1 and "--run tune: that is a tune run, made by `avdb tune` — give your run another name" in err, err
    assert counts(db) == before


@pytest.mark.parametrize("address", ["garbage", "tcp://", "tcp://host:notaport"])
def test_a_malformed_dask_address_is_one_line(address, synth_store, demo_corpus, tmp_path):
    pytest.importorskip("dask.distributed")
    folder = tmp_path / "in"
    folder.mkdir()
    for suffix in (".wav", ".TextGrid"):
        shutil.copy(demo_corpus / f"t001_r1{suffix}", folder / f"t001_r1{suffix}")
    code, _, err = cli("synth", folder, "-o", tmp_path / "out", "--dask", address, "--db", synth_store)
    assert code == 1 and err.count("\n") == 1 and f"--dask {address}: not a scheduler address" in err, err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.parametrize("name, says", [
    ("o.rhubarb.csv", "a .rhubarb file ends in .rhubarb.json or .rhubarb.tsv; this name would be written as .csv"),
    ("o.arkit.json", "a .arkit file ends in .arkit.csv; this name would be written as .json"),
])
def test_a_name_of_one_format_with_the_ending_of_another_is_refused(name, says, synth_store, demo_corpus, tmp_path):
    """``-o o.rhubarb.csv`` wrote the plain FAP CSV (the longest known ending wins), exit 0."""
    code, _, err = cli("synth", demo_corpus / "t001_r1.wav", "--labels", demo_corpus / "t001_r1.TextGrid",
                       "-o", tmp_path / name, "--db", synth_store)
    assert code == 1 and err.count("\n") == 1 and says in err, err
    assert not (tmp_path / name).exists()


def test_synth_labels_without_the_tier_say_to_name_it_with_tier(synth_store, demo_corpus, tmp_path):
    """The hint was session.toml's phone_tier, which synth never reads."""
    tg = tmp_path / "renamed.TextGrid"
    tg.write_text((demo_corpus / "t001_r1.TextGrid").read_text(encoding="utf-8").replace('"phones"', '"segments"'),
                  encoding="utf-8")
    code, _, err = cli("synth", demo_corpus / "t001_r1.wav", "--labels", tg, "-o", tmp_path / "o.fap",
                       "--db", synth_store)
    assert code == 1 and err.count("\n") == 1 and "no tier named 'phones'" in err and "with --tier" in err, err
    assert "session.toml" not in err


def test_a_run_replaced_by_other_settings_says_so(synth_store, tmp_path):
    """``synth --split test --run paper --method avdb`` replaced the stored paper run (both splits)
    without a word; it now warns, and a run made again with its own settings does not."""
    db = tmp_path / "s.duckdb"
    shutil.copy(synth_store, db)
    code, _, err = cli("synth", "--split", "test", "--run", "paper", "--method", "paper", "--db", db)
    assert code == 0 and "warning" not in err, err                 # the built store's own paper run, again
    code, _, err = cli("synth", "--split", "test", "--run", "paper", "--method", "avdb", "--db", db)
    assert code == 0 and "run 'paper' held takes synthesized with other settings; they were replaced" in err, err
    assert "give another --run NAME to keep both" in err           # (--run was given: "give --run NAME")


def test_a_labelled_take_whose_audio_is_digital_silence_is_refused(session_copy, db):
    """A muted or wrong channel (every sample 0) imported with no word: units with no sound to match.
    The neutral take, silent and labelled as silence, still imports."""
    import soundfile as sf

    folder = session_copy()
    (folder / "takes.tsv").write_bytes(TSV.format(rep=1).encode("utf-8"))
    info = sf.info(str(folder / "s001_r1.wav"))
    sf.write(str(folder / "s001_r1.wav"), np.zeros(info.frames, np.int16), info.samplerate, subtype="PCM_16")
    before = counts(db)
    code, _, err = cli("import", folder, "--db", db)
    assert code == 1 and err.count("\n") == 1, err
    assert "s001_r1.wav: the audio is digital silence (every sample 0), but s001_r1.TextGrid labels" in err, err
    assert counts(db) == before
