"""The online synthesizer (avdb.live.engine) against offline ``avdb synth`` and its own promises:
frames on k / fps, each decided look-ahead after its audio time, never changed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from avdb.calibration import calibration_of
from avdb.config import LiveConfig, replace
from avdb.corpus.audio import read_wav
from avdb.live.engine import OnlineSynthesizer
from avdb.live.frontend import LabelFrontEnd
from avdb.select.methods import AVDB, PAPER
from avdb.synthesis.synthesizer import Synthesizer


def first_test_take(store):
    with store.read() as duck:
        path = duck.execute("SELECT audio_path FROM takes WHERE split = 'test' ORDER BY name LIMIT 1").fetchone()[0]
    return Path(path), Path(path).with_suffix(".TextGrid")


def labels_of(textgrid):
    from avdb.corpus.labels import read_textgrid

    return [(iv.label, iv.start_s, iv.end_s) for iv in read_textgrid(textgrid).tier("phones")]


def stream(synth, wav, phones, *, lookahead_ms, fps, chunk=320):
    sel = synth.selector(synth.scope())
    live = OnlineSynthesizer(sel, LabelFrontEnd(phones), calibration=calibration_of(synth.store),
                             basis=synth.basis, cfg=LiveConfig(lookahead_ms=lookahead_ms, fps=fps))
    out = []
    for a in range(0, len(wav.samples), chunk):
        out.append(live.feed(wav.samples[a:a + chunk]))
    out.append(live.finish())
    return out


# The online smoothing does not yet hold the contact constraints of levers contact_keep / lip_floor
# (their solve is global over the utterance); the stream's ARKit lips are shut over bilabials by
# the phones (retarget.mouth.closure_mask) instead. Equality is checked without those two levers.
UNPINNED = {"contact_keep": 0.0, "lip_floor": 0.0}


@pytest.mark.parametrize("cfg", [PAPER, replace(AVDB, **UNPINNED),
                                 replace(AVDB, fap_smooth=1.0, lead_ms=10.0, guide_evidence=5.0, **UNPINNED)],
                         ids=["paper", "avdb", "avdb-more-levers"])
def test_a_look_ahead_over_the_stream_gives_the_offline_frames(built_store, cfg):
    store, _ = built_store
    wav_path, tg = first_test_take(store)
    synth = Synthesizer(store, cfg)
    offline = synth.file(wav_path, tg)
    parts = stream(synth, read_wav(wav_path), labels_of(tg), lookahead_ms=5000, fps=cfg.fps)
    assert sum(len(p) for p in parts[:-1]) == 0            # nothing decided before the end
    got = parts[-1]
    np.testing.assert_array_equal(got.t, offline.times)
    np.testing.assert_allclose(got.faps, offline.selection.frames, atol=1e-3)


def test_frames_come_once_each_on_the_grid_and_only_look_ahead_after_their_time(built_store):
    store, _ = built_store
    wav_path, tg = first_test_take(store)
    wav = read_wav(wav_path)
    parts = stream(Synthesizer(store, AVDB), wav, labels_of(tg), lookahead_ms=100, fps=60)
    k = np.concatenate([p.k for p in parts])
    np.testing.assert_array_equal(k, np.arange(int(np.floor(wav.duration_s * 60)) + 1))
    for p in parts[:-1]:
        if len(p):
            assert p.t.max() <= p.now - 0.1 + 1e-9            # decided once 100 ms of later audio is in
    assert sum(len(p) for p in parts[:-1]) > 0.8 * len(k)     # … and not held back to the end
    w = np.vstack([p.weights for p in parts])
    assert w.shape == (len(k), 52) and (w >= 0).all() and (w <= 1).all()


def test_streamed_frames_follow_the_offline_ones_closely_at_100_ms(built_store):
    """Fixed-lag decisions differ from the offline path in places; the motion must stay close."""
    store, _ = built_store
    wav_path, tg = first_test_take(store)
    synth = Synthesizer(store, AVDB)
    offline = synth.file(wav_path, tg).selection.frames
    parts = stream(synth, read_wav(wav_path), labels_of(tg), lookahead_ms=100, fps=AVDB.fps)
    got = np.vstack([p.faps for p in parts])
    ok = np.isfinite(offline).all(axis=0)
    cc = [np.corrcoef(got[:, j], offline[:, j])[0, 1] for j in np.flatnonzero(ok) if offline[:, j].std() > 1e-6]
    assert np.nanmean(cc) > 0.8
