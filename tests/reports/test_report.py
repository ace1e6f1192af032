"""The HTML report: structure, escaping of labels, safe file names, and a real browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from avdb.reports.context import slug
from avdb.reports.render import render_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.text, self.scripts, self._in_script = [], [], [], False

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        self._in_script = tag == "script"

    def handle_endtag(self, tag):
        self._in_script = False

    def handle_data(self, data):
        (self.scripts if self._in_script else self.text).append(data)


def parse(path: Path) -> Page:
    p = Page()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def test_pages_and_table(report):
    names = {p.name for p in report.iterdir()}
    assert {"index.html", "split-validation.html", "split-test.html", "audio"} <= names
    takes = sorted(report.glob("take-*.html"))
    assert len(takes) == 6                      # 4 validation + 2 test takes
    page = parse(report / "index.html")
    headers = [d for d in page.text if "phone_mean" in d or "validation" in d]
    assert any("paper validation" in h for h in headers) and any("phone_mean test" in h for h in headers)
    assert not any(h.strip().startswith("run ") for h in headers)     # the run's column says its name
    assert sum(1 for t, _ in page.tags if t == "tr") >= 16
    take = parse(takes[0])
    svgs = [a for t, a in take.tags if t == "polyline"]
    assert len(svgs) >= 30                      # recorded + synthesized for 15 FAPs
    audio = [a["src"] for t, a in take.tags if t == "audio"]
    assert audio and (report / audio[0]).exists()


def test_labels_are_text_not_markup(tmp_path, session_copy):
    """A TextGrid label that is HTML shows as text on every page."""
    from avdb.evaluate.run import evaluate_run
    from avdb.importer import import_path
    from avdb.select.methods import method_config
    from avdb.store import init_store
    from avdb.synthesis.synthesizer import synth_split

    folder = session_copy(takes=("neutral", "s001_r1", "s001_r2", "s001_r3", "s002_r1", "s002_r2", "s002_r3"))
    evil = "<script>alert(1)</script>"
    tg = folder / "s001_r3.TextGrid"
    text = tg.read_text(encoding="utf-8")
    first_label = re.findall(r'text = "([^"]+)"', text)[1]
    tg.write_text(text.replace(f'text = "{first_label}"', f'text = "{evil}"', 1), encoding="utf-8")
    (folder / "takes.tsv").write_text("take\tsentence\trepetition\ttext\tsplit\n"
                                      "s001_r1\ts1\t1\t<b>bold</b>\ttrain\ns001_r2\ts1\t2\t<b>bold</b>\ttrain\n"
                                      "s001_r3\ts1\t3\t<b>bold</b>\tvalidation\ns002_r1\ts2\t1\t\ttrain\n"
                                      "s002_r2\ts2\t2\t\ttrain\ns002_r3\ts2\t3\t\ttest\n", encoding="utf-8")
    store = init_store(tmp_path / "x.duckdb")
    import_path(store, folder)
    for split in ("validation", "test"):
        synth_split(store, split, cfg=method_config("paper"))
    evaluate_run(store)
    out = tmp_path / "rep"
    render_report(store, out)
    for page in out.glob("*.html"):
        html = page.read_text(encoding="utf-8")
        assert "<script>alert(1)" not in html and "<b>bold</b>" not in html, page.name
    take = next(out.glob("take-s001_r3-*.html"))
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in take.read_text(encoding="utf-8")


@pytest.mark.parametrize("name", ["../../x", "/etc/passwd", "a/b", "..", "C:\\temp\\x", "t\x00ake", "ünï code"])
def test_slugs_cannot_leave_the_folder(name):
    s = slug(name)
    assert re.fullmatch(r"[A-Za-z0-9_-]+", s)
    assert s != slug(name + "x")


def run_chromium(url: str, *extra: str, tmp: Path) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp}", "--enable-logging=stderr", "--v=0",
                           *extra, url], capture_output=True, text=True, timeout=120)


@pytest.mark.browser
@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed (apt-get install chromium)")
def test_pages_load_without_errors_and_play_moves_the_lips(report, tmp_path):
    for page in ["index.html", "split-test.html", sorted(report.glob("take-*.html"))[0].name]:
        r = run_chromium((report / page).as_uri(), "--dump-dom", tmp=tmp_path / page)
        assert r.returncode == 0
        console = [ln for ln in r.stderr.splitlines() if "CONSOLE" in ln and ("Error" in ln or "error" in ln)]
        assert not console, console
        assert "</html>" in r.stdout
    take = sorted(report.glob("take-*.html"))[0]
    r = run_chromium(take.as_uri() + "#autotest", "--virtual-time-budget=4000",
                     "--autoplay-policy=no-user-gesture-required", "--dump-dom", tmp=tmp_path / "auto")
    m = re.search(r'<pre id="autotest">(.*?)</pre>', r.stdout)
    assert m, r.stdout[-2000:]
    state = json.loads(m.group(1).replace("&quot;", '"'))
    assert state["errors"] == "" and state["playing"] and state["t"] > 0
    assert state["first"].startswith("M") and state["first"] != state["later"]
    shot = tmp_path / "player.png"
    run_chromium(take.as_uri(), f"--screenshot={shot}", "--window-size=1100,900", tmp=tmp_path / "shot")
    assert shot.exists() and shot.stat().st_size > 10_000


def test_a_run_not_yet_evaluated_says_so(built_copy, tmp_path):
    from avdb.select.methods import method_config
    from avdb.synthesis.synthesizer import synth_split

    store = built_copy
    synth_split(store, "test", run="not-evaluated", cfg=method_config("paper"))
    render_report(store, tmp_path, run="not-evaluated")
    html = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert "has not been evaluated yet" in html and "not captured" not in html


def test_the_unit_table_shows_where_the_path_got_expensive(report):
    """Each chosen unit's row ends in the path's running total: target + join costs summed so far."""
    take = sorted(report.glob("take-*.html"))[0]
    html = take.read_text(encoding="utf-8")
    table = html[html.index("<h2>Chosen units</h2>"):]
    table = table[:table.index("</table>")]
    header = re.findall(r"<th[^>]*>([^<]*)</th>", table)
    assert "running total" in header
    col = {h: j for j, h in enumerate(header)}
    rows = [re.findall(r"<td[^>]*>([^<]*)</td>", r) for r in re.findall(r"<tr><td>.*?</tr>", table)]
    assert rows
    total = 0.0
    for r in rows:
        total += float(r[col["target cost"]]) + float(r[col["join cost"]])
        assert float(r[col["running total"]]) == pytest.approx(total, abs=2e-3 * len(rows))
    running = [float(r[col["running total"]]) for r in rows]
    assert running == sorted(running)


def test_the_index_shows_the_stored_look_ahead_sweep_of_avdb_stream(built_copy, tmp_path):
    """``python -m avdb.live.measure sweep`` keeps its table in the store; the report shows it."""
    from avdb.store.live_io import save_sweep, stored_sweep

    store = built_copy
    sweep = {"split": "test", "takes": 2, "front_end": "corpus", "fps": 75.0, "measured_at": "2026-12-17 03:00 UTC",
             "levers": {"contact_keep": 1.0}, "offline": {"recognized": {"cc": 0.8806, "bilabial_closure": 0.89},
                                                          "true": {"cc": 0.9087, "bilabial_closure": 0.93}},
             "streamed": [{"lookahead_ms": 40, "cc": 0.7802, "bilabial_closure": 0.741, "dropped": 0, "frames": 244,
                           "latency_ms": {"p50": 56.0, "p95": 65.2}, "load": 1.5, "paced_take": "t009_r1"},
                          {"lookahead_ms": 100, "cc": 0.8732, "bilabial_closure": 1.0, "dropped": 0, "frames": 244,
                           "latency_ms": {"p50": 116.0, "p95": 126.4}, "load": 1.7, "paced_take": "t009_r1"}]}
    with store.begin() as conn:
        save_sweep(conn, sweep)
    with store.connect() as conn:
        assert stored_sweep(conn) == sweep
    render_report(store, tmp_path, run="paper")
    page = parse(tmp_path / "index.html")
    text = " ".join(" ".join(page.text).split())
    assert "the look-ahead of avdb stream" in text
    rows = [r for r in re.findall(r"<tr><td>(\d+)</td><td>([0-9.]+)</td><td>([0-9]+ %)</td><td>([0-9.]+)</td>"
                                  r"<td>([0-9.]+)</td><td>(\d+) of (\d+)</td>",
                                  (tmp_path / "index.html").read_text(encoding="utf-8"))]
    assert rows == [("40", "0.780", "74 %", "56.0", "65.2", "0", "244"), ("100", "0.873", "100 %", "116.0", "126.4", "0", "244")]
    assert "recognized by the same front end (CC 0.881, closure 89 %) and from the true labels (CC 0.909" in text
    assert "t009_r1" in text
