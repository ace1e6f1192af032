"""Importing session folders: counts, re-import, --replace, atomicity, and every bad input."""

from __future__ import annotations

import re

import numpy as np
import pytest

from avdb.corpus.mocap import read_trc, write_c3d, write_csv, write_trc
from avdb.errors import InputError
from avdb.importer import import_path
from avdb.store import open_store
from avdb.store.corpus_io import table_counts


def counts(store):
    with store.connect() as conn:
        c = table_counts(conn)
    c.pop("imports")
    return c


def test_import_fills_every_table(store, demo_corpus):
    r = import_path(store, demo_corpus)
    assert r.status == "imported" and r.takes == 4 * 3 + 2 + 1
    c = counts(store)
    assert c["takes"] == 15 and c["sessions"] == 1 and c["speakers"] == 1
    assert c["units"] == c["phones"] > 15 * 5
    assert c["mfcc_frames"] > c["fap_frames"] > 15 * 75
    with store.connect() as conn:
        splits = dict(conn.exec_driver_sql("SELECT split, count(*) FROM takes GROUP BY split").fetchall())
        units = conn.exec_driver_sql("SELECT count(*) FROM units WHERE prev_phone IS NULL").scalar()
    assert splits == {"train": 8, "validation": 4, "test": 2, "none": 1}
    assert units == 15  # one first unit per take, found by the window functions


def test_reimport_is_a_noop_that_says_so(store, demo_corpus):
    import_path(store, demo_corpus)
    before = counts(store)
    r = import_path(store, demo_corpus)
    assert r.status == "unchanged" and "nothing to do" in r.message
    assert counts(store) == before


def test_changed_content_needs_replace(store, session_copy):
    folder = session_copy()
    import_path(store, folder)
    for p in folder.glob("s001_r2.*"):
        p.unlink()
    with pytest.raises(InputError, match="--replace"):
        import_path(store, folder)
    assert counts(store)["takes"] == 3
    r = import_path(store, folder, replace=True)
    assert r.status == "replaced" and counts(store)["takes"] == 2


def test_crash_in_the_middle_leaves_no_trace(store, session_copy, demo_corpus, monkeypatch):
    import avdb.importer

    import_path(store, demo_corpus)
    before = counts(store)
    real_log = avdb.importer.log_import

    def boom(conn, path, content_hash, status, message):   # inside the write transaction, after every table
        if status == "imported":
            raise RuntimeError("simulated crash after part of the writes")
        real_log(conn, path, content_hash, status, message)

    monkeypatch.setattr(avdb.importer, "log_import", boom)
    with pytest.raises(RuntimeError):
        import_path(store, session_copy())
    assert counts(store) == before
    with store.connect() as conn:
        last = conn.exec_driver_sql('SELECT status, message FROM imports ORDER BY id DESC LIMIT 1').first()
    assert last[0] == "failed" and "simulated crash" in last[1]


def _textgrid(folder, take="s001_r1"):
    return folder / f"{take}.TextGrid"


def _edit(path, pattern, repl, count=1):
    text = path.read_text(encoding="utf-8")
    new = re.sub(pattern, repl, text, count=count)
    assert new != text
    path.write_text(new, encoding="utf-8")


BAD_CASES = {
    "overlap": (lambda f: _shift_interval(f, +0.0, -0.02), r"overlaps the previous interval", "and interval 3"),
    "gap": (lambda f: _shift_interval(f, +0.02, 0.0), r"gap of 20.0 ms", "between interval 2"),
    "trc_cut_short": (lambda f: (f / "s001_r1.trc").write_text("\n".join((f / "s001_r1.trc").read_text().split("\n")[:-40])),
                      r"the file ends early: its header declares NumFrames=\d+, and it holds \d+ frames", "line 3"),
    "cut_short": (lambda f: _textgrid(f).write_text("\n".join(_textgrid(f).read_text().splitlines()[:40])),
                  r"the file ends early: tier 'phones' declares \d+ intervals", "line 40, its last"),
    "past_end": (lambda f: _stretch_end(f, 0.5), r"past the audio end", "interval"),
    "unknown_tier": (lambda f: _edit(_textgrid(f), r'name = "phones"', 'name = "segments"'),
                     r"no tier named 'phones'; tiers present: 'segments', 'words'", "phone_tier"),
    "empty_tier": (lambda f: _empty_tier(f), r"the phone tier is empty", "tier 'phones'"),
    "missing_marker": (lambda f: _edit(f / "session.toml", r'"8.3" = "CORNER_L"', '"8.3" = "LIP_CORNER_LEFT"'),
                       r"marker 'LIP_CORNER_LEFT' named in session.toml is not in the file", "markers present"),
    "short_mocap": (lambda f: _truncate_trc(f, 0.5), r"mocap \(.*\) is shorter than the audio", "s001_r1.trc"),
    "non_finite": (lambda f: _poke_trc(f, np.inf), r"non-finite marker value", "frame"),
    "long_gap": (lambda f: _poke_trc(f, np.nan, length=25), r"gap of 25 frames is longer than max_gap=10", "marker 'CHIN'"),
    "rate_mismatch": (lambda f: _rerate_trc(f, 60.0), r"mocap frame rate 60 differs from 75", "s001_r"),
    "corrupt_wav": (lambda f: (f / "s001_r1.wav").write_bytes(b"RIFF\x00\x00garbage"), r"not a readable audio file", "s001_r1.wav"),
    "bad_take_name": (lambda f: _rename_take(f, "s001_r1", "bad\x07name"), r"take name .* is not allowed", "control characters"),
}


def _phones_block(path):
    text = path.read_text(encoding="utf-8")
    head, _, words = text.partition("    item [2]:")
    return text, head, "    item [2]:" + words


def _shift_interval(folder, dmin, dmax):
    """Move interval 3's xmin by dmin (gap) or interval 2's xmax by dmax (overlap)."""
    path = _textgrid(folder)
    text, head, rest = _phones_block(path)
    parts = head.split("        intervals [")
    if dmin:
        m = re.search(r"xmin = ([0-9.]+)", parts[3])
        parts[3] = parts[3].replace(m.group(0), f"xmin = {float(m.group(1)) + dmin:.6f}", 1)
    if dmax:
        m = re.search(r"xmin = ([0-9.]+)", parts[3])
        parts[3] = parts[3].replace(m.group(0), f"xmin = {float(m.group(1)) + dmax:.6f}", 1)
    path.write_text("        intervals [".join(parts) + rest, encoding="utf-8")


def _stretch_end(folder, by):
    """Labels (and the grid's own xmax) run ``by`` seconds past the audio."""
    path = _textgrid(folder)
    text = path.read_text(encoding="utf-8")
    end = re.search(r"^xmax = ([0-9.]+)", text, flags=re.M).group(1)
    path.write_text(text.replace(f"= {end}", f"= {float(end) + by:.6f}"), encoding="utf-8")


def _empty_tier(folder):
    path = _textgrid(folder)
    text, head, rest = _phones_block(path)
    top = head.split("        intervals: size")[0]
    path.write_text(top + "        intervals: size = 0\n" + rest, encoding="utf-8")


def _trc_edit(folder, fn):
    m = read_trc(folder / "s001_r1.trc")
    m2 = fn(m)
    write_trc(folder / "s001_r1.trc", m2)


def _truncate_trc(folder, keep):
    from avdb.corpus.mocap import Markers
    _trc_edit(folder, lambda m: Markers(m.labels, m.rate, m.xyz[: int(m.n_frames * keep)]))


def _poke_trc(folder, value, length=1):
    from avdb.corpus.mocap import Markers

    def f(m):
        xyz = m.xyz.copy()
        xyz[40:40 + length, m.index("CHIN"), :] = value
        return Markers(m.labels, m.rate, xyz)
    _trc_edit(folder, f)


def _rerate_trc(folder, rate):
    from avdb.corpus.mocap import Markers
    _trc_edit(folder, lambda m: Markers(m.labels, rate, m.xyz))


def _rename_take(folder, old, new):
    for p in list(folder.glob(f"{old}.*")):
        p.rename(folder / (new + p.name[len(old):]))


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_is_one_clear_message_and_store_unchanged(case, store, session_copy, demo_corpus):
    import_path(store, demo_corpus)
    before = counts(store)
    folder = session_copy()
    breaker, message, place = BAD_CASES[case]
    breaker(folder)
    with pytest.raises(InputError) as err:
        import_path(store, folder)
    text = str(err.value)
    assert re.search(message, text), text
    assert place in text, text
    assert "\n" not in text
    assert counts(store) == before
    path = store.path
    store.close()
    reopened = open_store(path)
    assert counts(reopened) == before
    with reopened.connect() as conn:
        status = conn.exec_driver_sql("SELECT status FROM imports ORDER BY id DESC LIMIT 1").scalar()
    assert status == "failed"


def test_short_gaps_are_filled_and_counted(store, session_copy):
    folder = session_copy()
    _poke_trc(folder, np.nan, length=4)
    r = import_path(store, folder)
    assert "missing marker frames interpolated" in r.message


def test_trc_c3d_csv_give_the_same_frames(tmp_path, session_copy):
    from avdb.corpus.mocap import read_c3d, read_csv

    folder = session_copy()
    m = read_trc(folder / "s001_r1.trc")
    write_c3d(tmp_path / "x.c3d", m)
    write_csv(tmp_path / "x.csv", m)
    for other in (read_c3d(tmp_path / "x.c3d"), read_csv(tmp_path / "x.csv")):
        assert other.labels == m.labels and other.n_frames == m.n_frames
        assert abs(other.rate - m.rate) < 1e-3
        np.testing.assert_allclose(other.xyz, m.xyz, atol=1e-3, equal_nan=True)


@pytest.mark.parametrize("fmt", ["trc", "csv"])
def test_a_bad_marker_value_is_named_by_file_line_and_column(tmp_path, session_copy, fmt):
    """numpy's message counted data rows from 0 ("row 13"), not the line an editor shows."""
    from avdb.corpus.mocap import read_csv

    m = read_trc(session_copy() / "s001_r1.trc")
    path = tmp_path / f"x.{fmt}"
    (write_trc if fmt == "trc" else write_csv)(path, m)
    lines = path.read_text().split("\n")
    sep = "\t" if fmt == "trc" else ","
    first = 7 if fmt == "trc" else 2                   # the first data line an editor shows
    n = first + 12                                      # the 13th frame
    fields = lines[n - 1].split(sep)
    column = 2 + 3 * 2 + 1 if fmt == "trc" else 1 + 3 * 2 + 1   # the third marker's Y
    fields[column] = "1.2.3"
    lines[n - 1] = sep.join(fields)
    path.write_text("\n".join(lines))
    with pytest.raises(InputError) as err:
        (read_trc if fmt == "trc" else read_csv)(path)
    marker = m.labels[2]
    name = f"{marker} Y" if fmt == "trc" else f"{marker}_y"
    assert str(err.value) == (f"{path} (line {n}, column {column + 1} {name!r}): '1.2.3' is not a number — "
                              "missing values must be empty fields")


def test_csv_and_c3d_sessions_import_like_trc(tmp_path, session_copy):
    from avdb.store import init_store

    results = {}
    for kind in ("trc", "c3d", "csv"):
        folder = session_copy(name=f"s_{kind}")
        for trc in folder.glob("*.trc"):
            m = read_trc(trc)
            if kind != "trc":
                (write_c3d if kind == "c3d" else write_csv)(trc.with_suffix(f".{kind}"), m)
                trc.unlink()
        st = init_store(tmp_path / f"{kind}.duckdb")
        import_path(st, folder)
        with st.connect() as conn:
            results[kind] = np.array(conn.exec_driver_sql("SELECT fap3, fap53 FROM fap_frames ORDER BY take_id, frame").fetchall(), float)
    np.testing.assert_allclose(results["c3d"], results["trc"], atol=0.05)
    np.testing.assert_allclose(results["csv"], results["trc"], atol=0.05)


def test_corrupt_c3d_names_the_file(session_copy, store):
    folder = session_copy()
    (folder / "s001_r1.trc").unlink()
    (folder / "s001_r1.c3d").write_bytes(b"\x02P" + b"\x00" * 600)
    with pytest.raises(InputError, match=r"s001_r1.c3d: corrupt or unreadable C3D"):
        import_path(store, folder)


def test_audio_rate_mismatch_within_session(session_copy, store):
    import soundfile as sf

    folder = session_copy()
    y, sr = sf.read(folder / "s001_r2.wav")
    from avdb.corpus.audio import resample
    sf.write(folder / "s001_r2.wav", resample(y, sr, 22050), 22050)
    with pytest.raises(InputError, match="audio sample rate 22050 differs from 16000"):
        import_path(store, folder)


def test_session_name_that_is_a_path_is_refused(store, session_copy):
    folder = session_copy()
    _edit(folder / "session.toml", r'name = "copy"', 'name = "../../x"')
    with pytest.raises(InputError, match=r"session name '../../x' is not allowed"):
        import_path(store, folder)
    assert counts(store)["sessions"] == 0
