"""The take page's player: front (outer and inner lips, jaw) and profile from the shared geometry;
a midsagittal capture (real MOCHA take) drawn in profile only, with no synthesized curve for the
FAPs it did not capture and no 'nan' for its missing text. Checked in headless Chromium."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from avdb.config import FAP_IDS
from avdb.render.face import player_geometry
from avdb.reports.render import render_report

SHARED = next((p / "shared" for p in Path(__file__).resolve().parents if (p / "shared" / "data").is_dir()),
              Path("shared"))
MOCHA = SHARED / "data" / "real" / "mocha"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
MIDSAGITTAL_FAPS = (3, 14, 16, 17, 51, 52)


def player_data(html: str) -> dict:
    m = re.search(r'<script type="application/json" id="player-data">(.*?)</script>', html, re.S)
    return json.loads(m.group(1))


def plots(html: str) -> dict[int, str]:
    return {int(m.group(1)): m.group(2) for m in re.finditer(
        r'<div class="plot"><div>#(\d+) .*?</div>(.*?)</div>\s*(?=<div class="plot">|</div>\s*$|</div>\s*</div>)', html, re.S)}


def autotest(page: Path, tmp: Path) -> dict:
    r = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp}", "--virtual-time-budget=4000",
                        "--autoplay-policy=no-user-gesture-required", "--dump-dom", page.as_uri() + "#autotest"],
                       capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="autotest">(.*?)</pre>', r.stdout)
    assert m, r.stdout[-2000:]
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.fixture(scope="module")
def mocha_report(tmp_path_factory, demo_corpus):
    if not MOCHA.is_dir():
        pytest.skip("../shared/data/real/mocha is not present")
    from avdb.importer import import_path
    from avdb.select.methods import method_config
    from avdb.store import init_store
    from avdb.store.corpus_ops import paper_split, set_split
    from avdb.synthesis.synthesizer import synth_split

    store = init_store(tmp_path_factory.mktemp("mocha") / "m.duckdb")
    import_path(store, demo_corpus)
    with store.begin() as conn:
        paper_split(conn)
    import_path(store, MOCHA, fmt="mocha")
    with store.begin() as conn:
        set_split(conn, "fsew0_001", "test")
    synth_split(store, "test", run="paper", cfg=method_config("paper"))
    out = tmp_path_factory.mktemp("mocha-report")
    render_report(store, out, run="paper")
    store.close()
    return out


def test_demo_player_has_front_profile_and_inner_lips(report):
    page = sorted(report.glob("take-*.html"))[0]
    html = page.read_text(encoding="utf-8")
    for which in ("recorded", "synth"):
        for part in ("lip", "inner", "jaw", "upper", "lower"):
            assert f'id="{part}-{which}"' in html
    data = player_data(html)
    assert data["midsagittal"] is False and data["geometry"] == json.loads(json.dumps(player_geometry()))


def test_mocha_take_is_drawn_as_what_was_captured(mocha_report):
    (page,) = mocha_report.glob("take-fsew0_001-*.html")
    html = page.read_text(encoding="utf-8")
    assert "“nan”" not in html and not re.search(r"</h1>\s*<p>“", html)      # MOCHA has no text: none shown
    data = player_data(html)
    assert data["midsagittal"] is True
    assert 'id="lip-recorded"' not in html and "no lateral FDPs" in html       # no broken front outline
    assert 'id="upper-recorded"' in html and 'id="lower-synth"' in html
    p = plots(html)
    assert set(p) == set(FAP_IDS)
    for f in FAP_IDS:
        if f in MIDSAGITTAL_FAPS:
            assert re.search(r'class="rec" points="[\d.]', p[f]) and re.search(r'class="syn" points="[\d.]', p[f]), f
        else:   # FAPs 15, 53…60: not captured, so no synthesized curve either
            assert "not captured" in p[f] and "polyline" not in p[f], f
    cols = [FAP_IDS.index(f) for f in FAP_IDS if f not in MIDSAGITTAL_FAPS]
    assert all(row[j] is None for row in data["synth"]["faps"] for j in cols)
    assert any(row[FAP_IDS.index(3)] is not None for row in data["synth"]["faps"])


@pytest.mark.browser
@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed (apt-get install chromium)")
def test_player_plays_front_and_profile_in_chromium(report, tmp_path):
    page = sorted(report.glob("take-*.html"))[0]
    state = autotest(page, tmp_path / "a")
    assert state["errors"] == "" and state["playing"] and state["t"] > 0 and not state["midsagittal"]
    assert state["first"].startswith("M") and state["first"].endswith("Z") and state["first"] != state["later"]
    assert state["firstProfile"].startswith("M") and state["firstProfile"] != state["laterProfile"]
    assert state["inner"].startswith("M") and state["inner"].count("L") > 20


@pytest.mark.browser
@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed (apt-get install chromium)")
def test_mocha_player_moves_the_profile_in_chromium(mocha_report, tmp_path):
    (page,) = mocha_report.glob("take-fsew0_001-*.html")
    state = autotest(page, tmp_path / "m")
    assert state["errors"] == "" and state["playing"] and state["midsagittal"]
    assert state["firstProfile"].startswith("M") and state["firstProfile"] != state["laterProfile"]
    nums = [float(v) for v in re.findall(r"-?\d+\.\d+", state["laterProfile"])]
    assert all(abs(v) < 200 for v in nums)          # a face-sized outline, not points flung off
