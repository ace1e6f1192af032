"""Property: whatever bytes or values a reader is given, it raises only avdb's own errors.

Each reader gets (a) valid small seed files mutated at the byte level (flips, inserts, deletes,
splices), (b) the same seeds with number tokens swapped for hostile values (nan, inf, 0, -1,
1e308, huge integers, words), and for session.toml (c) documents built from arbitrary TOML
values. What a reader *accepts* must also be sane: finite positive rates, marker coordinates
finite or NaN (missing) and in range, label times finite and ≥ 0, FAPU finite and > 0.

CI runs a modest number of examples per reader (the whole file in ~20 s). A longer run:

    AVDB_FUZZ_EXAMPLES=1000 AVDB_FUZZ_REPORT=fuzz.json pytest tests/corpus/test_fuzz.py

``AVDB_FUZZ_REPORT`` writes the tally (tried / clear error / accepted, per reader) as JSON.
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avdb.config import LIMITS
from avdb.errors import AvdbError

EXAMPLES = int(os.environ.get("AVDB_FUZZ_EXAMPLES", "30"))
FUZZ = settings(max_examples=EXAMPLES, deadline=3000, derandomize="AVDB_FUZZ_EXAMPLES" not in os.environ, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
TALLY: dict[str, Counter] = {}


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    out = os.environ.get("AVDB_FUZZ_REPORT")
    if out:
        total = sum((c for c in TALLY.values()), Counter())
        Path(out).write_text(json.dumps({"examples_per_reader": EXAMPLES, "total": dict(total),
                                         "readers": {k: dict(v) for k, v in sorted(TALLY.items())}}, indent=1))


def attempt(reader: str, fn, check=None):
    """Call ``fn``; an AvdbError is a clear refusal, anything else fails the property."""
    tally = TALLY.setdefault(reader, Counter())
    tally["tried"] += 1
    try:
        result = fn()
    except AvdbError as exc:
        assert str(exc) and "\n" not in str(exc), repr(exc)
        tally["clear_error"] += 1
        return None
    tally["accepted"] += 1
    if check is not None:
        check(result)
    return result


# --- seeds --------------------------------------------------------------------------------------

def _markers(n=12, k=3):
    from avdb.corpus.mocap import Markers

    rng = np.random.default_rng(0)
    xyz = rng.normal(0, 20, (n, k, 3))
    xyz[3, 1, :] = np.nan
    return Markers(tuple(f"M{i}" for i in range(k)), 100.0, xyz)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, bytes]:
    import scipy.io
    import soundfile as sf

    from avdb.corpus.labels import Interval, write_textgrid
    from avdb.corpus.mocap import write_c3d, write_csv, write_trc
    from avdb.formats.fap import write_fap

    d = tmp_path_factory.mktemp("seeds")
    m = _markers()
    write_trc(d / "a.trc", m)
    write_csv(d / "a.csv", m)
    write_c3d(d / "a.c3d", m)
    ivs = [Interval(0.0, 0.05, "sil"), Interval(0.05, 0.08, "a"), Interval(0.08, 0.12, "sil")]
    write_textgrid(d / "a.TextGrid", {"phones": ivs, "words": ivs[1:2]}, xmax=0.12)
    write_fap(d / "a.fap", np.arange(30, dtype=float).reshape(2, 15), fps=25.0)
    sf.write(d / "a.wav", np.zeros(64), 8000, subtype="PCM_16")
    rng = np.random.default_rng(1)
    ema = np.column_stack([np.arange(8) / 500.0, np.ones(8), rng.normal(0, 500, (8, 20))])
    txy = np.column_stack([np.arange(8) * 6866.0, rng.normal(0, 5000, (8, 16))])
    txy[0, 1:3] = 1000000
    np.savetxt(d / "a.ema", ema, fmt="%.3f")
    np.savetxt(d / "a.txy", txy, fmt="%.0f")
    dt = [("NAME", "O"), ("SRATE", "O"), ("SIGNAL", "O"), ("PHONES", "O"), ("SENTENCE", "O")]
    ph = np.array([(np.array([0.0, 0.5]), "sil"), (np.array([0.5, 1.0]), "AA1")],
                  dtype=[("OFFS", "O"), ("LABEL", "O")])
    el = np.empty(3, dtype=dt)
    el[0] = ("AUDIO", 4000.0, rng.normal(0, 0.1, 4000), ph, "a canoe")
    for k, s in enumerate(["UL", "LL"], 1):
        el[k] = (s, 100.0, rng.normal(0, 5, (100, 6)), np.array([]), "")
    scipy.io.savemat(d / "M01_S01_R01.mat", {"data": el})
    out = {p.suffix.lstrip(".").lower(): p.read_bytes() for p in d.iterdir()}
    out["toml"] = (b'speaker = "s1"\nname = "n1"\nunits = "mm"\naxes = ["-y", "z", "x"]\nmax_gap = 10\n'
                   b'head = ["A", "B", "C"]\n[markers]\n"8.1" = "LIP"\n[fapu]\nMNS0 = 30.0\n')
    out["tsv"] = b"take\tsentence\trepetition\ttext\tsplit\nt1\ts1\t1\thello\ttrain\nt2\ts1\t2\tx\ttest\n"
    out["lab"] = b"0.0 0.5 sil\n0.5 0.9 ii\n0.9 1.2 sil\n"
    return out


HOSTILE = [b"nan", b"NaN", b"inf", b"-inf", b"0", b"-1", b"1e308", b"-1e308", b"1e-320", b"99999999999999999999",
           b"abc", b"", b"1,5", b"0x10", b'"', b"\x00", b"\xff\xfe", b"\t\t", b"\n", b"[1]", b"true"]
NUMBER = re.compile(rb"-?\d+(\.\d+)?(e[-+]?\d+)?")


@st.composite
def mutated(draw, seed: bytes):
    """``seed`` after a few byte-level edits and/or hostile number swaps."""
    data = bytearray(seed)
    numbers = [m.span() for m in NUMBER.finditer(seed)][:2000]
    for _ in range(draw(st.integers(1, 5))):
        kind = draw(st.sampled_from(["flip", "insert", "delete", "number", "number", "truncate", "dup"]))
        if kind == "number" and numbers:
            a, b = draw(st.sampled_from(numbers))
            if b <= len(data):
                data[a:b] = draw(st.sampled_from(HOSTILE))
            continue
        if not data:
            data += draw(st.binary(max_size=16))
            continue
        i = draw(st.integers(0, len(data) - 1))
        if kind == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif kind == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=16))
        elif kind == "delete":
            del data[i:i + draw(st.integers(1, 64))]
        elif kind == "truncate":
            del data[i:]
        else:
            data[i:i] = data[i:i + draw(st.integers(1, 256))] * draw(st.integers(1, 20))
    return bytes(data)


def inputs(seed_key: str):
    """Mutated seeds most of the time, raw bytes sometimes."""
    return st.one_of(st.binary(max_size=512), st.deferred(lambda: mutated(SEEDS[seed_key])),
                     st.deferred(lambda: mutated(SEEDS[seed_key])))


SEEDS: dict[str, bytes] = {}


@pytest.fixture(scope="module", autouse=True)
def _seeds(seeds):
    SEEDS.update(seeds)


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


# --- checks on what readers accept -------------------------------------------------------------

def sane_markers(m) -> None:
    assert math.isfinite(m.rate) and 0 < m.rate <= LIMITS.max_mocap_rate, m.rate
    assert m.xyz.ndim == 3 and m.xyz.shape[1:] == (len(m.labels), 3)
    assert not np.isinf(m.xyz).any()
    assert np.nanmax(np.abs(m.xyz), initial=0) <= LIMITS.max_marker_abs_mm


def sane_labels(lf) -> None:
    for ivs in lf.tiers.values():
        assert len(ivs) <= LIMITS.max_intervals
        for iv in ivs:
            assert math.isfinite(iv.start_s) and math.isfinite(iv.end_s) and iv.start_s >= 0 and iv.end_s >= 0


def sane_audio(a) -> None:
    assert a.rate == 16000 and LIMITS.min_audio_rate <= a.source_rate <= LIMITS.max_audio_rate
    assert len(a.samples) > 0 and np.isfinite(a.samples).all()
    assert np.abs(a.samples).max() <= LIMITS.max_sample_abs * 1.5     # (resampling may overshoot a bit)


def sane_spec(s) -> None:
    assert all(math.isfinite(v) and 0 < v <= 10_000 for v in s.fapu.values())
    assert isinstance(s.max_gap, int) and 0 <= s.max_gap <= LIMITS.max_gap_frames
    assert isinstance(s.lowpass_hz, float) and 0 <= s.lowpass_hz <= 1000
    assert s.format == "session" and s.units in ("mm", "cm", "m", "um", "µm") or s.units.strip().lower()
    assert len(s.head) <= LIMITS.max_markers and all(isinstance(h, str) for h in s.head)


def sane_fap(f) -> None:
    assert math.isfinite(f.fps) and f.fps > 0
    assert not np.isinf(f.values).any() and f.values.shape[1] == 68


# --- the readers ---------------------------------------------------------------------------------

MARKER_READERS = {"trc": "read_trc", "csv": "read_csv", "c3d": "read_c3d"}


@pytest.mark.parametrize("kind", list(MARKER_READERS))
@FUZZ
@given(data=st.data())
def test_marker_readers_raise_only_avdb_errors(kind, data, work):
    from avdb.corpus import mocap

    path = work / f"m.{kind}"
    path.write_bytes(data.draw(inputs(kind)))
    attempt(kind, lambda: getattr(mocap, MARKER_READERS[kind])(path), sane_markers)


@FUZZ
@given(data=st.data())
def test_textgrid_reader_raises_only_avdb_errors(data, work):
    from avdb.corpus.labels import read_textgrid

    path = work / "l.TextGrid"
    raw = data.draw(inputs("textgrid"))
    if data.draw(st.booleans()):
        raw = raw.decode("utf-8", "replace").encode(data.draw(st.sampled_from(["utf-16", "latin-1", "utf-8-sig"])),
                                                    "replace")
    path.write_bytes(raw)
    attempt("textgrid", lambda: read_textgrid(path), sane_labels)


@FUZZ
@given(data=st.data())
def test_lab_reader_raises_only_avdb_errors(data, work):
    from avdb.corpus.labels import read_lab

    path = work / "l.lab"
    path.write_bytes(data.draw(inputs("lab")))
    attempt("lab", lambda: read_lab(path), sane_labels)


@st.composite
def wav_headers(draw):
    """A RIFF/WAVE header with fuzzed fields (format, channels, rate, bits, sizes) and some data."""
    fmt = draw(st.sampled_from([1, 3, 0, 2, 0xFFFE, draw(st.integers(0, 0xFFFF))]))
    channels = draw(st.sampled_from([1, 2, 0, 255, draw(st.integers(0, 0xFFFF))]))
    rate = draw(st.sampled_from([16000, 1, 0, 3999, 384001, 2**31, draw(st.integers(0, 2**32 - 1))]))
    bits = draw(st.sampled_from([16, 32, 64, 8, 24, 0, 7, draw(st.integers(0, 0xFFFF))]))
    body = draw(st.binary(max_size=256))
    if draw(st.booleans()) and fmt == 3 and bits in (32, 64):
        vals = draw(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=bits), max_size=32))
        body = struct.pack(f"<{len(vals)}{'f' if bits == 32 else 'd'}", *vals)
    data_size = draw(st.sampled_from([len(body), 0, 2**32 - 1, draw(st.integers(0, 2**32 - 1))]))
    block = max(1, channels * bits // 8) & 0xFFFF
    head = (b"RIFF" + struct.pack("<I", (36 + data_size) & 0xFFFFFFFF) + b"WAVEfmt "
            + struct.pack("<IHHIIHH", 16, fmt, channels, rate, (rate * block) & 0xFFFFFFFF, block, bits)
            + b"data" + struct.pack("<I", data_size))
    return head + body


@FUZZ
@given(data=st.data())
def test_wav_reader_raises_only_avdb_errors(data, work):
    from avdb.corpus.audio import read_wav

    path = work / "a.wav"
    path.write_bytes(data.draw(st.one_of(wav_headers(), inputs("wav"))))
    attempt("wav", lambda: read_wav(path), sane_audio)


# session.toml built from arbitrary TOML values (and mutated text)
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


scalars = st.one_of(st.integers(-2**70, 2**70), st.floats(), st.text(max_size=12), st.booleans())
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)
KEYS = ["speaker", "name", "units", "axes", "neutral", "phone_tier", "word_tier", "markers", "head", "fapu",
        "max_gap", "lowpass_hz", "format"]


@st.composite
def toml_docs(draw):
    doc = {"speaker": draw(st.one_of(st.just("s1"), values))}
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=5, unique=True)):
        if key == "fapu":
            doc[key] = draw(st.one_of(values, st.dictionaries(st.sampled_from(["MNS0", "MW0", "ENS0", "ES0"]),
                                                              scalars, max_size=4)))
        elif key == "head":
            doc[key] = draw(st.one_of(values, st.lists(st.text(max_size=4), max_size=6)))
        else:
            doc[key] = draw(values)
    return "\n".join(f"{k} = {_toml_value(v)}" for k, v in doc.items()).encode("utf-8", "surrogatepass")


@FUZZ
@given(data=st.data())
def test_session_toml_reader_raises_only_avdb_errors(data, work):
    from avdb.corpus.session import read_spec

    folder = work / "session"
    folder.mkdir(exist_ok=True)
    (folder / "session.toml").write_bytes(data.draw(st.one_of(toml_docs(), inputs("toml"))))
    attempt("session.toml", lambda: read_spec(folder), sane_spec)


@FUZZ
@given(data=st.data())
def test_takes_tsv_reader_raises_only_avdb_errors(data, work):
    from avdb.corpus.session import read_takes_tsv

    folder = work / "takes"
    folder.mkdir(exist_ok=True)
    (folder / "takes.tsv").write_bytes(data.draw(inputs("tsv")))

    def check(rows):
        for r in rows.values():
            rep = r.get("repetition")
            assert rep in (None, "") or (isinstance(rep, int) and 1 <= rep <= LIMITS.max_repetition)

    attempt("takes.tsv", lambda: read_takes_tsv(folder), check)


@FUZZ
@given(data=st.data())
def test_fap_reader_raises_only_avdb_errors(data, work):
    from avdb.formats.fap import read_fap

    path = work / "a.fap"
    path.write_bytes(data.draw(inputs("fap")))
    attempt("fap", lambda: read_fap(path), sane_fap)


@FUZZ
@given(data=st.data())
def test_hprc_reader_raises_only_avdb_errors(data, work):
    from avdb.config import ImportConfig
    from avdb.corpus.adapters.hprc import load_hprc

    folder = work / "hprc"
    folder.mkdir(exist_ok=True)
    (folder / "M01_S01_R01.mat").write_bytes(data.draw(inputs("mat")))

    def check(session):
        for t in session.takes:
            sane_markers(t.markers)
            sane_audio(t.audio)

    attempt("hprc", lambda: load_hprc([folder / "M01_S01_R01.mat"], ImportConfig()), check)


@pytest.mark.parametrize("kind", ["ema", "txy"])
@FUZZ
@given(data=st.data())
def test_mocha_xrmb_readers_raise_only_avdb_errors(kind, data, work):
    from avdb.corpus.adapters.mocha import read_ema
    from avdb.corpus.adapters.xrmb import read_txy

    path = work / f"a.{kind}"
    path.write_bytes(data.draw(inputs(kind)))
    attempt(kind, lambda: (read_ema if kind == "ema" else read_txy)(path), sane_markers)


def test_the_seeds_themselves_are_accepted(seeds, work):
    """The mutations start from files every reader accepts (so refusals are the mutations')."""
    from avdb.corpus.adapters.mocha import read_ema
    from avdb.corpus.adapters.xrmb import read_txy
    from avdb.corpus.audio import read_wav
    from avdb.corpus.labels import read_lab, read_textgrid
    from avdb.corpus.mocap import read_c3d, read_csv, read_trc
    from avdb.corpus.session import read_spec, read_takes_tsv
    from avdb.formats.fap import read_fap

    for kind, reader in {"trc": read_trc, "csv": read_csv, "c3d": read_c3d, "ema": read_ema, "txy": read_txy}.items():
        (work / f"seed.{kind}").write_bytes(seeds[kind])
        sane_markers(reader(work / f"seed.{kind}"))
    for kind, reader in {"textgrid": read_textgrid, "lab": read_lab}.items():
        (work / f"seed.{kind}").write_bytes(seeds[kind])
        sane_labels(reader(work / f"seed.{kind}"))
    (work / "seed.wav").write_bytes(seeds["wav"])
    sane_audio(read_wav(work / "seed.wav"))
    (work / "seed.fap").write_bytes(seeds["fap"])
    sane_fap(read_fap(work / "seed.fap"))
    folder = work / "seed"
    folder.mkdir()
    (folder / "session.toml").write_bytes(seeds["toml"])
    (folder / "takes.tsv").write_bytes(seeds["tsv"])
    sane_spec(read_spec(folder))
    assert read_takes_tsv(folder)["t2"]["repetition"] == 2


@pytest.mark.parametrize("call, message", [
    ("csv_no_rows", "no data rows"),
    ("fap_inf_frames", "bad header"),
    ("takes_tsv_empty", "takes.tsv is empty"),
])
def test_direct_calls_of_the_probe(call, message, tmp_path):
    """The probe's direct parser calls: read_csv without data rows, read_fap with an ``inf`` frame
    count, read_takes_tsv of an empty file."""
    from avdb.corpus.mocap import read_csv
    from avdb.corpus.session import read_takes_tsv
    from avdb.formats.fap import read_fap

    with pytest.raises(AvdbError, match=message):
        if call == "csv_no_rows":
            (tmp_path / "a.csv").write_text("time,A_x,A_y,A_z\n")
            read_csv(tmp_path / "a.csv")
        elif call == "fap_inf_frames":
            (tmp_path / "a.fap").write_text("2.1 x 25 inf\n")
            read_fap(tmp_path / "a.fap")
        else:
            (tmp_path / "takes.tsv").write_text("")
            read_takes_tsv(tmp_path)


# --- whole imports: one file of a session mutated -----------------------------------------------

SESSION_FILES = ["session.toml", "takes.tsv", "s001_r1.TextGrid", "s001_r1.trc", "s001_r1.wav"]


def non_finite_cells(store) -> dict[str, int]:
    """Cells of every floating column (and the units' acoustic vectors) that are inf or NaN."""
    import sqlalchemy as sa

    from avdb.store import schema

    bad = {}
    with store.connect() as conn:
        for table in schema.metadata.sorted_tables:
            for col in table.columns:
                if isinstance(col.type, (sa.Float, sa.REAL, sa.Double)):
                    n = conn.exec_driver_sql(f'SELECT count(*) FROM {table.name} WHERE isinf("{col.name}") '
                                             f'OR isnan("{col.name}")').scalar()
                    if n:
                        bad[f"{table.name}.{col.name}"] = n
        n = conn.exec_driver_sql("SELECT count(*) FROM units WHERE len(list_filter(acoustic, "
                                 "lambda x: isnan(x) OR isinf(x))) > 0").scalar()
        if n:
            bad["units.acoustic"] = n
        n = conn.exec_driver_sql("SELECT count(*) FROM phones WHERE start_s < 0 OR end_s <= start_s").scalar()
        if n:
            bad["phones.times"] = n
    return bad


@pytest.fixture(scope="module")
def session_seed(tmp_path_factory, demo_corpus) -> Path:
    import shutil

    d = tmp_path_factory.mktemp("session-seed") / "fz"
    d.mkdir()
    toml = (demo_corpus / "session.toml").read_text(encoding="utf-8")
    (d / "session.toml").write_text(toml.replace('name = "demo"', 'name = "fz"'), encoding="utf-8")
    (d / "takes.tsv").write_text("take\tsentence\trepetition\ttext\tsplit\nneutral\t\t\t\tnone\n"
                                 "s001_r1\ts001\t1\thello\ttrain\n", encoding="utf-8")
    for t in ("neutral", "s001_r1"):
        for p in demo_corpus.glob(f"{t}.*"):
            shutil.copy(p, d / p.name)
    return d


@settings(FUZZ, max_examples=max(6, EXAMPLES // 4), deadline=20000)
@given(data=st.data())
def test_import_of_a_mutated_session_fails_cleanly_or_stores_only_finite_values(data, session_seed, work):
    import shutil

    from avdb.importer import import_path
    from avdb.store import init_store

    folder = work / "import" / "fz"
    if folder.exists():
        shutil.rmtree(folder.parent)
    shutil.copytree(session_seed, folder)
    name = data.draw(st.sampled_from(SESSION_FILES))
    path = folder / name
    path.write_bytes(data.draw(mutated(path.read_bytes())))
    store = init_store(work / "import" / "s.duckdb")
    try:
        attempt("import", lambda: import_path(store, folder),
                lambda r: (lambda bad: not bad or pytest.fail(f"{name}: non-finite cells {bad}"))(non_finite_cells(store)))
    finally:
        store.close()


def test_a_reader_crash_is_a_clear_error_and_the_next_file_still_reads(tmp_path, seeds):
    """scipy's loadmat segfaults on some damaged .mat files (the long fuzz run found one): the
    reader runs in a child process, so a crash is one InputError and the next file reads."""
    import ctypes

    from avdb.corpus.adapters.hprc import isolated, read_hprc

    with pytest.raises(AvdbError, match=r"bad.mat: the file reader crashed on this file: it is damaged"):
        isolated(tmp_path / "bad.mat", ctypes.string_at, 0)        # reads address 0: a segfault
    (tmp_path / "M01_S01_R01.mat").write_bytes(seeds["mat"])
    assert sorted(read_hprc(tmp_path / "M01_S01_R01.mat")) == ["AUDIO", "LL", "UL"]


def test_the_fap_fdps_the_validation_asks_for_are_those_of_the_fap_table():
    from avdb.corpus.session import FAP_FDPS
    from avdb.featurize.fap import FAP_TABLE

    assert set(FAP_FDPS) == {fdp for fdp, *_ in FAP_TABLE.values()}
