"""``avdb evaluate --labels``: how good the aligner's labels are, and what they cost the animation.

For every take of a split: forced alignment from the sentence text and free recognition, against
the take's real labels — boundary agreement (% within 20 and 50 ms), phone error rate — and the
FAP CC of synthesis from aligned / recognized labels beside synthesis from the true labels.
"""

from __future__ import annotations

import time

import numpy as np

from avdb.align.service import align_features, load_aligner, pronunciations, take_features
from avdb.config import FAP_COLUMNS
from avdb.corpus.labels import Interval
from avdb.evaluate.metrics import cc, nanmean
from avdb.select.methods import method_config
from avdb.select.synth import Synthesizer, make_targets
from avdb.store.db import Store, fetch_arrays
from avdb.store.frames_io import mfcc_by_take, phones_by_take


def edit_distance(a: list[str], b: list[str]) -> int:
    d = np.arange(len(b) + 1)
    for i, x in enumerate(a, 1):
        prev, d[0] = d.copy(), i
        for j, y in enumerate(b, 1):
            d[j] = min(prev[j] + 1, d[j - 1] + 1, prev[j - 1] + (x != y))
    return int(d[-1])


def boundary_errors(aligned: list[Interval], true: list[tuple[str, float, float]]) -> np.ndarray:
    """|Δt| of every speech-phone boundary (start and end), matched in order (s)."""
    a = [iv for iv in aligned if iv.label != "sil"]
    t = [q for q in true if q[0] != "sil"]
    if len(a) != len(t):
        return np.full(2 * len(t), np.inf)
    return np.abs(np.array([[iv.start_s - q[1], iv.end_s - q[2]] for iv, q in zip(a, t)]).reshape(-1))


def evaluate_labels(store: Store, *, split: str = "test", method: str = "avdb") -> dict:
    cfg = method_config(method)
    with store.connect() as conn:
        hmm = load_aligner(conn)
        feats = take_features(conn, "t.split = ?", (split,))
        true = phones_by_take(conn, "t.split = ?", (split,))
        info = fetch_arrays(conn, "SELECT t.id, t.duration_s, se.text FROM takes t LEFT JOIN sentences se "
                            "ON se.id = t.sentence_id WHERE t.split = ? ORDER BY t.id", (split,))
        prons = pronunciations(conn)
        mf = mfcc_by_take(conn, "t.split = ?", (split,))
        rec = fetch_arrays(conn, f"SELECT f.take_id, f.t_s, {', '.join(FAP_COLUMNS)} FROM fap_frames f JOIN takes t "
                           "ON t.id = f.take_id WHERE t.split = ? ORDER BY f.take_id, f.frame", (split,))
    errors, sub, ref = [], 0, 0
    labels = {"true": [], "aligned": [], "recognized": []}
    speech, t_align, t_recog = 0.0, 0.0, 0.0
    ids = [int(k) for k in info["id"]]
    for k, dur, text in zip(ids, info["duration_s"], info["text"]):
        x = feats[k]
        speech += float(dur)
        t0 = time.perf_counter()
        al, _, _ = align_features(hmm, x, float(dur), text=str(text), corpus_prons=prons)
        t1 = time.perf_counter()
        rc, _, _ = align_features(hmm, x, float(dur), text=None, corpus_prons=prons)
        t_align, t_recog = t_align + t1 - t0, t_recog + time.perf_counter() - t1
        errors.append(boundary_errors(al, true[k]))
        t_seq = [p for p, _, _ in true[k] if p != "sil"]
        sub += edit_distance(t_seq, [iv.label for iv in rc if iv.label != "sil"])
        ref += len(t_seq)
        labels["true"].append([(p, a, b) for p, a, b in true[k]])
        labels["aligned"].append([(iv.label, iv.start_s, iv.end_s) for iv in al])
        labels["recognized"].append([(iv.label, iv.start_s, iv.end_s) for iv in rc])
    e = np.concatenate(errors) if errors else np.zeros(0)
    out = {"split": split, "takes": len(ids), "boundaries": int(len(e)),
           "within_20ms": round(float(np.mean(e <= 0.02)) if len(e) else float("nan"), 4),
           "within_50ms": round(float(np.mean(e <= 0.05)) if len(e) else float("nan"), 4),
           "phone_error_rate": round(sub / max(ref, 1), 4),
           "aligner_x_realtime": round(speech / max(t_align, 1e-9), 1),
           "recognizer_x_realtime": round(speech / max(t_recog, 1e-9), 1),
           "cc": {}}
    recorded = np.column_stack([rec[c] for c in FAP_COLUMNS])
    synthesizer = Synthesizer(store, cfg, speaker="all")
    for kind, per_take in labels.items():
        targets, times = [], []
        for k, ph in zip(ids, per_take):
            mt, mc = mf[k]
            targets.append(make_targets([p for p, _, _ in ph], [a for _, a, _ in ph], [b for _, _, b in ph],
                                        mt, mc))
            times.append(rec["t_s"][rec["take_id"] == k])
        res = synthesizer.select(targets, times)
        synth = np.vstack([r.frames for r in res])
        order = np.concatenate([np.flatnonzero(rec["take_id"] == k) for k in ids])
        out["cc"][kind] = round(nanmean(cc(synth, recorded[order])), 4)
    return out
