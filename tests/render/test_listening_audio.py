"""HPRC's speech (kept inside its .mat at an arbitrary level) is played the same way by the video and
the report: one normalisation, peak at 0.9 of full scale."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import REAL

MAT = REAL / "hprc" / "M01_B01_S01_R01_N.mat"
pytestmark = pytest.mark.skipif(not MAT.exists(), reason="../shared/data/real/hprc is not present")


def test_video_and_report_play_the_same_normalised_hprc_audio(tmp_path, monkeypatch):
    import soundfile as sf

    from avdb.corpus.adapters.hprc import hprc_audio
    from avdb.render.video import hprc_listening_audio, load_audio
    from avdb.reports.render import copy_audio

    raw, sr = hprc_audio(MAT)
    x, rate = hprc_listening_audio(MAT)
    assert rate == sr and np.abs(x).max() == pytest.approx(0.9)
    np.testing.assert_allclose(x * np.abs(raw).max() / 0.9, raw, rtol=1e-9)
    video, vrate = load_audio(str(MAT))
    assert vrate == sr and video.dtype == np.float32 and np.allclose(video, x, atol=1e-7)

    import avdb.store.corpus_io as cio

    monkeypatch.setattr(cio, "take_audio_path", lambda conn, take_id: str(MAT))   # the take's stored path
    (tmp_path / "audio").mkdir()
    name = copy_audio(None, {"id": 1, "name": "M01"}, tmp_path)
    played, prate = sf.read(str(tmp_path / name))
    assert prate == sr and np.allclose(played, x, atol=2 / 32768)      # 16-bit PCM of the same samples
