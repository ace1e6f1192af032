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


@pytest.mark.parametrize("cfg", [PAPER, AVDB, replace(AVDB, fap_smooth=1.0, lead_ms=10.0, guide_evidence=5.0)],
                         ids=["paper", "avdb", "avdb-more-levers"])
def test_a_look_ahead_over_the_stream_gives_the_offline_frames(built_store, cfg):
    """Every built-in lever on, contact_keep's contacts and lip_floor's bound included."""
    assert cfg.method == "paper" or (cfg.contact_keep and cfg.lip_floor)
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


def test_streams_updated_in_lock_step_get_the_frames_they_get_alone(live_model, test_take):
    """update_many (how avdb live serves its sessions) batches the search, the rendering and the ARKit
    map of several streams: each gets exactly the frames it would get alone."""
    from avdb.live.engine import update_many

    x = read_wav(test_take[0]).samples
    delays = (0, 4800, 11200)                         # three streams, started 0, 0.3 and 0.7 s apart
    def run(together: bool):
        engines = [live_model.stream(aligner="corpus") for _ in delays]
        out = [[] for _ in delays]
        for step in range(0, len(x) + max(delays) + 320, 320):
            live = []
            for i, (e, d) in enumerate(zip(engines, delays)):
                a = step - d
                if 0 <= a < len(x):
                    e.mfcc.accept(x[a:a + 320])
                    e.front.accept(x[a:a + 320], e.mfcc)
                    live.append(i)
            frames = update_many([engines[i] for i in live]) if together else \
                [engines[i]._update(final=False) for i in live]
            for i, f in zip(live, frames):
                out[i].append(f)
        for i, e in enumerate(engines):
            out[i].append(e.finish())
            e.close()
        return [(np.concatenate([f.k for f in o]), np.vstack([f.faps for f in o]), np.vstack([f.weights for f in o]),
                 e.rows) for o, e in zip(out, engines)]

    for (k1, f1, w1, r1), (k2, f2, w2, r2) in zip(run(True), run(False)):
        np.testing.assert_array_equal(k1, k2)
        assert r1 == r2                                # the same units, decided at the same moments
        np.testing.assert_allclose(f1, f2, rtol=1e-5, atol=1e-4)   # float rounding (float32 guide, time axis)
        np.testing.assert_allclose(w1, w2, atol=1e-5)


def test_the_streamed_lips_never_pass_through_each_other(live_model, test_take):
    """Lever lip_floor (built in): no frame sent closes the lips beyond the speaker's closed level."""
    from avdb.config import FAP_IDS

    assert live_model.select_cfg.lip_floor
    x = read_wav(test_take[0]).samples
    engine = live_model.stream(aligner="corpus")
    parts = [engine.feed(x[a:a + 320]) for a in range(0, len(x), 320)] + [engine.finish()]
    engine.close()
    faps = np.vstack([p.faps for p in parts])
    closure = faps[:, FAP_IDS.index(51)] + faps[:, FAP_IDS.index(52)]
    level = np.nanmax(live_model.selector.lip_level)
    assert closure.max() <= level + 1e-6


def peak_closures(faps, t, phones):
    """The peak lip closure (FAP 51 + 52) over each bilabial's frames."""
    from avdb.config import FAP_IDS

    c = faps[:, FAP_IDS.index(51)] + faps[:, FAP_IDS.index(52)]
    from avdb.phones import normalise_phone

    spans = [(t >= a) & (t < b) for p, a, b in phones if normalise_phone(p) in ("p", "b", "m")]
    return np.array([c[m].max() for m in spans if m.any()])


def test_at_100_ms_the_stream_keeps_the_units_lip_closures(built_store):
    """Lever contact_keep online: each /p b m/ of three test takes closes about as far as offline
    synthesis closes it, and further than the stream without the lever does."""
    store, _ = built_store
    with store.read() as duck:
        paths = [Path(r[0]) for r in duck.execute("SELECT audio_path FROM takes WHERE split = 'test' ORDER BY name "
                                                  "LIMIT 3").fetchall()]
    peaks: dict[float, list] = {1.0: [[], []], 0.0: [[], []]}
    for keep in peaks:
        cfg = replace(AVDB, contact_keep=keep)
        synth = Synthesizer(store, cfg)
        for wav_path in paths:
            phones = labels_of(wav_path.with_suffix(".TextGrid"))
            off = synth.file(wav_path, wav_path.with_suffix(".TextGrid"))
            parts = stream(synth, read_wav(wav_path), phones, lookahead_ms=100, fps=cfg.fps)
            t = np.concatenate([p.t for p in parts])
            peaks[keep][0].append(peak_closures(np.vstack([p.faps for p in parts]), t, phones))
            peaks[keep][1].append(peak_closures(off.selection.frames, off.times, phones))
    (kept, offline), (loose, _) = ([np.concatenate(x) for x in peaks[k]] for k in (1.0, 0.0))
    assert len(kept) >= 4
    assert (kept >= offline - 0.05 * np.abs(offline)).all()
    assert kept.mean() > loose.mean()
