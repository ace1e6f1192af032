"""Issue 29: every output is written to a temporary file beside it and renamed into place
(:func:`avdb.formats.outpath.atomic_output`). A folder where the file should be, a read-only folder,
a full disk, a link, an error of the writer or a kill leave no output file behind (and an older
file as it was), and say one line; `avdb export` and `avdb synth -o` check the same things first.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from avdb.errors import InputError
from avdb.formats.outpath import check_output_file
from avdb.outputs import atomic_output, sweep_stale, write_text
from tests.cli_runner import run_avdb

SUFFIXES = (".fap", ".csv", ".json", ".arkit.csv", ".rhubarb.json", ".rhubarb.tsv", ".visemes.json", ".glb", ".mp4")
ROOT = Path(__file__).resolve().parents[2]


def one_line_error(r, path) -> None:
    assert r.returncode == 1, (r.returncode, r.stdout, r.stderr)
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1, r.stderr
    assert str(path) in r.stderr and "Traceback" not in r.stderr, r.stderr


def leftovers(folder: Path, *keep: str) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


# -- the mechanism -------------------------------------------------------------------------------

def test_a_written_file_is_complete_and_nothing_else_is_left(tmp_path):
    out = tmp_path / "x.fap"
    write_text(out, "2.1 x 75 0\n")
    assert out.read_text() == "2.1 x 75 0\n" and leftovers(tmp_path) == ["x.fap"]
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask          # the mode of any new file, not 0600


def test_a_failing_writer_leaves_the_older_file_as_it_was(tmp_path):
    out = tmp_path / "x.csv"
    out.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output(out) as tmp:
            tmp.write_text("half")
            raise RuntimeError("the writer's own bug")
    with pytest.raises(InputError, match=r"x\.csv: cannot be written: the disk is full") as e:
        with atomic_output(out) as tmp:
            tmp.write_text("half")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert "\n" not in str(e.value)
    assert out.read_text() == "old" and leftovers(tmp_path) == ["x.csv"]


@pytest.mark.parametrize("kind", ["link", "dangling_link", "folder", "fifo"])
def test_an_output_that_is_a_link_or_no_regular_file_is_refused(tmp_path, kind):
    target = tmp_path / "elsewhere" / "target.fap"
    target.parent.mkdir()
    out = tmp_path / "x.fap"
    if kind == "link":
        target.write_text("keep")
        out.symlink_to(target)
    elif kind == "dangling_link":
        out.symlink_to(target)
    elif kind == "folder":
        out.mkdir()
    else:
        os.mkfifo(out)
    what = {"link": "symbolic link", "dangling_link": "symbolic link", "folder": "is a folder",
            "fifo": "not a regular file"}[kind]
    for check in (lambda: check_output_file(out), lambda: write_text(out, "new")):
        with pytest.raises(InputError, match=what):
            check()
    assert (target.read_text() == "keep") if kind == "link" else not target.exists()
    assert leftovers(tmp_path) == ["elsewhere", "x.fap"]


def test_the_temporary_file_of_a_killed_writer_is_removed_by_the_next_write(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".x.fap.{dead.pid}-0123abcd.tmp.fap"
    live = tmp_path / f".y.fap.{os.getppid()}-0123abcd.tmp.fap"      # a writer still running: kept
    stale.write_text("partial")
    live.write_text("partial")
    (tmp_path / "user.tmp.fap").write_text("a user's file")             # not ours: kept
    assert sweep_stale(tmp_path) == 1
    assert leftovers(tmp_path) == [live.name, "user.tmp.fap"]


@pytest.mark.skipif(os.geteuid() == 0, reason="running as root: a read-only folder is writable anyway")
def test_a_read_only_folder_is_one_line(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("chmod does not make the folder read-only here")
        with pytest.raises(InputError, match="not writable"):
            write_text(ro / "x.fap", "x")
        assert leftovers(ro) == []
    finally:
        ro.chmod(0o755)


def test_a_folder_that_refuses_the_temporary_file_is_one_line(tmp_path, monkeypatch):
    """What a read-only folder or file system answers (EACCES, EROFS) when the temporary file is
    created — simulated, so that it is tested as root too."""
    import avdb.formats.outpath as outpath

    real_open = os.open
    for code in (errno.EACCES, errno.EROFS):
        def refuse(path, flags, mode=0o777, *, code=code):
            if ".tmp" in str(path):
                raise OSError(code, os.strerror(code))
            return real_open(path, flags, mode)

        monkeypatch.setattr(outpath.os, "open", refuse)
        with pytest.raises(InputError, match=r"x\.glb: cannot be written: the folder .* is not writable"):
            write_text(tmp_path / "x.glb", "x")
        assert leftovers(tmp_path) == []


# -- through the command line, for every suffix ------------------------------------------------------

@pytest.fixture(scope="module")
def db(built_store):
    store, _ = built_store
    store.close()                # the CLI opens the file itself (the fixture's engine reopens on use)
    return store.path


@pytest.fixture(scope="module")
def inputs(demo_corpus):
    return demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"


def export(db, out, *more):
    return run_avdb("export", "--run", "paper", "--take", "t001_r1", "-o", out, "--db", db, *more)


def synth(db, inputs, out, *more):
    wav, tg = inputs
    return run_avdb("synth", wav, "--labels", tg, "--method", "paper", "-o", out, "--db", db, *more)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_a_folder_where_the_output_should_be(db, inputs, tmp_path, suffix):
    out = tmp_path / f"x{suffix}"
    out.mkdir()
    for r in (export(db, out), synth(db, inputs, out)):
        one_line_error(r, out)
        assert "is a folder" in r.stderr
    assert leftovers(tmp_path) == [out.name] and leftovers(out) == []


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_an_output_that_is_a_link_is_not_written_through(db, inputs, tmp_path, suffix):
    target = tmp_path / "elsewhere" / f"target{suffix}"
    target.parent.mkdir()
    target.write_bytes(b"keep")
    out = tmp_path / f"x{suffix}"
    out.symlink_to(target)
    for r in (export(db, out), synth(db, inputs, out)):
        one_line_error(r, out)
        assert "symbolic link" in r.stderr
    assert target.read_bytes() == b"keep" and out.is_symlink()
    assert leftovers(tmp_path) == ["elsewhere", out.name]


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_a_full_disk_leaves_nothing_and_says_one_line(db, inputs, tmp_path, suffix, monkeypatch):
    """ENOSPC when the finished temporary file is put in place (the last write the disk needs)."""
    import avdb.formats.outpath as outpath

    def full(src, dst):
        assert Path(src).stat().st_size > 0 and Path(src).parent == Path(dst).parent
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outpath.os, "replace", full)
    out = tmp_path / f"x{suffix}"
    for r in (export(db, out, "--fps", "10"), synth(db, inputs, out, "--fps", "10")):
        one_line_error(r, out)
        assert "the disk is full" in r.stderr
        assert leftovers(tmp_path) == []
    old = tmp_path / f"old{suffix}"
    old.write_bytes(b"the older file")
    one_line_error(export(db, old, "--fps", "10"), old)
    assert old.read_bytes() == b"the older file" and leftovers(tmp_path) == [old.name]


CUT_SHORT = """
import json, resource, sys
from tests.cli_runner import run_avdb
resource.setrlimit(resource.RLIMIT_FSIZE, (100, 100))
db, folder, suffixes = sys.argv[1], sys.argv[2], sys.argv[3:]
out = [run_avdb("export", "--run", "paper", "--take", "t001_r1", "-o", f"{folder}/x{s}", "--fps", "10", "--db", db)
       for s in suffixes]
print(json.dumps([[r.returncode, r.stdout, r.stderr] for r in out]))
"""


def test_every_writer_cut_short_by_the_disk_leaves_nothing(db, tmp_path):
    """The real thing, in a child process: writes past 100 bytes fail (RLIMIT_FSIZE, EFBIG), inside
    numpy, pygltflib and FFmpeg alike."""
    import json

    from tests.cli_runner import CliResult

    r = subprocess.run([sys.executable, "-c", CUT_SHORT, str(db), str(tmp_path), *SUFFIXES], cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    for suffix, res in zip(SUFFIXES, json.loads(r.stdout.splitlines()[-1]), strict=True):
        one_line_error(CliResult(*res), tmp_path / f"x{suffix}")
    assert leftovers(tmp_path) == []


def test_a_kill_during_a_video_leaves_no_output(db, tmp_path):
    """kill -9 while the .mp4 is being encoded: no x.mp4 (the probe found 48-byte files), and the
    hidden temporary file is gone after the next write into the folder."""
    out = tmp_path / "x.mp4"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "avdb", "export", "--run", "paper", "--take", "t001_r1", "-o", str(out),
                          "--fps", "500", "--db", str(db)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        tmp = [q for q in tmp_path.iterdir() if q.name.startswith(".x.mp4.")]
        if tmp and tmp[0].stat().st_size > 0:
            break
        time.sleep(0.02)
    assert p.poll() is None, "the export ended before it could be killed"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert not out.exists() and len(leftovers(tmp_path)) == 1          # only the hidden temporary file
    one = tmp_path / "y.fap"
    r = export(db, one)
    assert r.returncode == 0, r.stderr
    assert leftovers(tmp_path) == ["y.fap"]


def test_export_of_every_take_checks_the_folder_first(db, tmp_path):
    r = run_avdb("export", "--run", "paper", "-o", tmp_path / "missing" / "all.fap", "--db", db)
    one_line_error(r, tmp_path / "missing" / "all.fap")
    assert "does not exist" in r.stderr and leftovers(tmp_path) == []


def test_export_labels_into_a_file_is_one_line(db, tmp_path):
    (tmp_path / "labels").write_text("a file")
    r = run_avdb("export-labels", "-o", tmp_path / "labels", "--db", db)
    one_line_error(r, tmp_path / "labels")
