"""A batch writes inside its output folder only, one file per row, at the asked frame rate, with
what each output's format needs (issues 24 and 29)."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avdb.errors import InputError
from avdb.select.methods import PAPER
from avdb.synthesis.batch import read_manifest, synth_batch
from tests.cli_runner import run_avdb as avdb


def manifest(tmp_path, demo_corpus, rows: list[tuple[str, str]], name="m.tsv"):
    """A manifest of (take, out) rows with each take's own TextGrid."""
    lines = ["audio\tlabels\tout"] + [f"{demo_corpus / f'{t}.wav'}\t{demo_corpus / f'{t}.TextGrid'}\t{o}"
                                      for t, o in rows]
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


@pytest.mark.parametrize("out", ["../x", "/tmp/avdb-escape-x", "../../../../tmp/deep/x", "a/../../x"])
def test_an_out_leaving_the_folder_is_refused_before_any_work(built_store, demo_corpus, tmp_path, out):
    store, _ = built_store
    m = manifest(tmp_path, demo_corpus, [("t001_r1", "ok"), ("t002_r1", out)])
    with pytest.raises(InputError, match=r"m\.tsv line 3.*leaves the output folder"):
        synth_batch(store, m, tmp_path / "out", cfg=PAPER)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    assert not (tmp_path / "x").exists() and not os.path.exists("/tmp/avdb-escape-x.fap")
    assert not os.path.exists("/tmp/deep")


def test_symlinks_are_never_written_through(built_store, demo_corpus, tmp_path):
    store, _ = built_store
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "link").symlink_to(elsewhere, target_is_directory=True)
    m = manifest(tmp_path, demo_corpus, [("t001_r1", "link/x")])
    with pytest.raises(InputError, match="outside the output folder"):
        synth_batch(store, m, out, cfg=PAPER)
    (out / "t001_r1.fap").symlink_to(tmp_path / "dangling.fap")      # a dangling link named like an output
    m = manifest(tmp_path, demo_corpus, [("t001_r1", "")], name="m2.tsv")
    with pytest.raises(InputError, match="is a symbolic link"):
        synth_batch(store, m, out, cfg=PAPER)
    assert not list(elsewhere.iterdir()) and not (tmp_path / "dangling.fap").exists()


@pytest.mark.parametrize("rows", [[("t002_r1", ""), ("t001_r1", "t002_r1.fap")],
                                  [("t001_r1", "q.fap"), ("t002_r1", "q")],
                                  [("t001_r1", "./q.fap"), ("t002_r1", "q.fap")]])
def test_two_rows_on_one_file_name_both(built_store, demo_corpus, tmp_path, rows):
    store, _ = built_store
    m = manifest(tmp_path, demo_corpus, rows)
    with pytest.raises(InputError, match=r"line 3: writes the same file .* as .*line 2"):
        synth_batch(store, m, tmp_path / "out", cfg=PAPER)


def test_an_empty_labels_field_is_named(tmp_path, demo_corpus):
    p = tmp_path / "e.tsv"
    p.write_text(f"audio\tlabels\n{demo_corpus / 't001_r1.wav'}\t\n", encoding="utf-8")
    with pytest.raises(InputError, match="line 2.*the labels field is empty"):
        read_manifest(p)


def test_fps_and_out_suffixes_pick_what_each_format_needs(built_store, demo_corpus, tmp_path):
    store, _ = built_store
    m = manifest(tmp_path, demo_corpus, [("t001_r1", "a.arkit.csv"), ("t002_r1", "b")])
    r = synth_batch(store, m, tmp_path / "out", cfg=PAPER, formats="csv,visemes.json", fps=30)
    assert not r.failed, r.failed
    arkit = (tmp_path / "out" / "a.arkit.csv").read_text().splitlines()
    csv = (tmp_path / "out" / "b.csv").read_text().splitlines()
    vis = json.loads((tmp_path / "out" / "b.visemes.json").read_text())
    assert vis["fps"] == 30
    duration = float(csv[-1].split(",")[0])
    assert abs(len(csv) - 1 - (duration * 30 + 1)) <= 1         # 30 fps, not the default 75
    assert len(arkit) > 10


def test_the_command_names_each_input_whose_text_does_not_cover_it(built_store, demo_corpus, tmp_path):
    """A transcript that plainly does not cover its speech is refused by name in a batch, as in
    one-file synthesis, and written with a warning naming it under --force."""
    store, _ = built_store
    store.close()
    db = tmp_path / "s.duckdb"                      # a copy: the shared store stays without an aligner
    shutil.copy(store.path, db)
    avdb("train-aligner", "--db", db)
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(demo_corpus / "s001_r3.wav", d / "partial.wav")
    (d / "partial.txt").write_text("the", encoding="utf-8")
    shutil.copy(demo_corpus / "s002_r3.wav", d / "fine.wav")
    r = avdb("synth", d, "-o", tmp_path / "out", "--method", "paper", "--db", db)
    assert r.returncode == 1 and "partial" in r.stdout and "unexplained" in r.stdout, r.stdout
    assert (tmp_path / "out" / "fine.fap").exists() and not (tmp_path / "out" / "partial.fap").exists()
    r = avdb("synth", d, "-o", tmp_path / "out", "--method", "paper", "--force", "--db", db)
    assert r.returncode == 0 and "partial: " in r.stderr and "unexplained" in r.stderr, r.stderr


NAMES = st.lists(st.sampled_from(["a", "b", ".", "..", "/", "_", "-", ".fap", ".csv"]), min_size=1,
                 max_size=6).map("".join)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(outs=st.lists(NAMES, min_size=1, max_size=3))
def test_fuzzed_out_columns_never_leave_the_folder(built_store, demo_corpus, tmp_path_factory, outs):
    store, _ = built_store
    root = tmp_path_factory.mktemp("fz")
    m = manifest(root, demo_corpus, [("t001_r1", o.replace("\t", "")) for o in outs])
    out = root / "out"
    try:
        r = synth_batch(store, m, out, cfg=PAPER)
    except InputError as exc:
        assert "line" in str(exc)
    else:
        for it in r.items:
            for p in it.outputs:
                assert out.resolve() in (out / os.path.relpath(p, out)).resolve().parents
    inside = {p for p in root.rglob("*")}
    assert all(p == m or p == out or out in p.parents for p in inside)
