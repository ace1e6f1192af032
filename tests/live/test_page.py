"""The live page in headless Chromium, a demo take's WAV as the fake microphone: the page resamples
it to 16 kHz, streams it to the server and draws the face from the frames it gets back. The drawn
lips must open on the take's vowels and close on its bilabials (its own TextGrid says when)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.config import LiveConfig
from avdb.live.server import LiveServer, ServerThread
from avdb.phones import is_vowel, normalise_phone
from tests.live.browser import CHROMIUM, page_value

pytestmark = pytest.mark.browser


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed")
def test_the_page_face_opens_on_vowels_and_closes_on_bilabials(live_model, test_take, tmp_path):
    import soundfile as sf

    wav, labels = test_take
    duration = sf.info(str(wav)).duration
    # a generous drop margin: this test is about what the page draws, not about a loaded machine's latency
    srv = LiveServer(live_model, cfg=LiveConfig(drop_margin_ms=60_000), aligner="corpus")
    thread = ServerThread(srv)
    try:
        res = page_value(f"http://127.0.0.1:{thread.port}/#autotest={duration:.2f}", "window.avdbLive.result",
                         wav=wav, profile=tmp_path / "chromium", timeout_s=120)
    finally:
        thread.stop()
    assert res.get("done") and not res["errors"], res.get("errors")
    assert res["close"]["code"] == 1000 and res["summary"]["sent"] == res["frames"]
    rec = res["record"]
    assert len(rec) >= 0.9 * duration * 60            # (the fake device may start a few ms late)
    t = np.array([r["t"] for r in rec])
    gap = np.array([r["gap"] for r in rec])           # the drawn inner-lip opening, mm
    assert all(r["latency_ms"] is not None and r["page_ms"] is not None for r in rec)

    def during(a, b, pad=0.04):
        return gap[(t >= a - pad) & (t <= b + pad)]

    phones = [(normalise_phone(p), a, b) for p, a, b in labels]
    vowels = [during(a, b).max() for p, a, b in phones if is_vowel(p) and len(during(a, b))]
    bilabials = [during(a, b).min() for p, a, b in phones if p in ("p", "b", "m") and len(during(a, b))]
    rest = float(np.median(gap[t < phones[0][2]]))    # the face before the first word
    assert bilabials, "the take has bilabials"
    assert np.median(vowels) > rest + 1.5             # the lips part on the vowels (mm) …
    assert max(bilabials) < min(np.median(vowels), rest) and np.median(bilabials) <= 0.5   # … and meet on p, b, m


def test_the_live_page_and_the_report_player_draw_the_face_with_one_script():
    """face.js poses and draws the face for both pages; each page carries it inline (no network)."""
    from avdb.config import LiveConfig
    from avdb.live.server import PAGE, page_html
    from avdb.reports.render import TEMPLATES

    face = (TEMPLATES / "face.js").read_text(encoding="utf-8")
    assert face in page_html(LiveConfig())
    assert "asset('face.js')" in (TEMPLATES / "take.html").read_text(encoding="utf-8")
    for script in (PAGE / "live.js", TEMPLATES / "player.js"):
        text = script.read_text(encoding="utf-8")
        assert "avdbFace(" in text and "function posed" not in text and "function controls" not in text
