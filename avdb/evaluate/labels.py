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
from avdb.evaluate import boundaries
from avdb.evaluate.metrics import cc, nanmean
from avdb.select.methods import store_config
from avdb.store import labels_io
from avdb.store.db import Store
from avdb.store.frames_io import mfcc_by_take, phones_by_take, recorded_frames
from avdb.synthesis.synthesizer import Synthesizer
from avdb.synthesis.targets import make_targets


def edit_distance(a: list[str], b: list[str]) -> int:
    d = np.arange(len(b) + 1)
    for i, x in enumerate(a, 1):
        prev, d[0] = d.copy(), i
        for j, y in enumerate(b, 1):
            d[j] = min(prev[j] + 1, d[j - 1] + 1, prev[j - 1] + (x != y))
    return int(d[-1])


def boundary_errors(aligned, true) -> np.ndarray:
    """|Δt| (s) of the start and end of every speech phone of ``true``, to the nearest boundary of
    ``aligned`` (the one rule of ``evaluate/boundaries.py``)."""
    return boundaries.boundary_errors(aligned, true)[0]


def evaluate_labels(store: Store, *, split: str = "test", method: str = "avdb") -> dict:
    """Boundary agreement, phone error rate and FAP CC from true / aligned / recognized labels of
    ``split``, synthesized with the store's configuration of ``method`` (as ``avdb synth`` uses)."""
    cfg = store_config(store, method)
    with store.connect() as conn:
        hmm = load_aligner(conn)
        feats = take_features(conn, "t.split = ?", (split,))
        true = phones_by_take(conn, "t.split = ?", (split,))
        info = labels_io.split_texts(conn, split)
        prons = pronunciations(conn)
        mf = mfcc_by_take(conn, "t.split = ?", (split,))
        rec = recorded_frames(conn, split=split)
    errors, sub, ref = [], 0, 0
    labels: dict[str, list[list[tuple[str, float, float]]]] = {"true": [], "aligned": [], "recognized": []}
    speech, t_align, t_recog = 0.0, 0.0, 0.0
    ids = [int(k) for k in info["id"]]
    for k, dur, text in zip(ids, info["duration_s"], info["text"]):
        x = feats[k]
        speech += float(dur)
        t0 = time.perf_counter()
        al, _, _ = align_features(hmm, x, float(dur), text=str(text), corpus_prons=prons, check_coverage=False)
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
    out: dict = {"split": split, "takes": len(ids), "boundaries": int(len(e)),
           "within_20ms": round(float(np.mean(e <= 0.02)) if len(e) else float("nan"), 4),
           "within_50ms": round(float(np.mean(e <= 0.05)) if len(e) else float("nan"), 4),
           "phone_error_rate": round(sub / max(ref, 1), 4),
           "aligner_x_realtime": round(speech / max(t_align, 1e-9), 1),
           "recognizer_x_realtime": round(speech / max(t_recog, 1e-9), 1),
           "cc": {}}
    recorded = np.column_stack([rec[c] for c in FAP_COLUMNS])
    synthesizer = Synthesizer(store, cfg, speaker="all", writes=True)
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


def matched_boundary_errors(labels: list[tuple[str, float, float]], reference: list[tuple[str, float, float]]):
    """|Δt| (s) of the start and end of every speech phone of ``reference`` to the nearest boundary
    of ``labels`` (``evaluate/boundaries.py``); and the number of reference speech phones that
    ``labels`` leaves in silence (no speech phone of ``labels`` overlaps them)."""
    speech = [(a, b) for p, a, b in boundaries.normalise_labels(labels) if p != "sil"]
    ref = [(a, b) for p, a, b in boundaries.normalise_labels(reference) if p != "sil"]
    unmatched = sum(not any(min(b, d) > max(a, c) for c, d in speech) for a, b in ref)
    return boundaries.boundary_errors(labels, reference)[0], unmatched


def signed_errors(labels, reference) -> tuple[np.ndarray, list[str]]:
    """The boundary errors of ``evaluate/boundaries.py`` with their sign (s; + where ``labels``' nearest
    boundary is later than the reference's), in its order (start, end of every reference speech
    phone), and the phone class of each."""
    err, classes = boundaries.boundary_errors(labels, reference)
    edges = np.unique([t for _, a, b in boundaries.normalise_labels(labels) for t in (a, b)])
    ref = np.array([t for p, a, b in boundaries.normalise_labels(reference) if p != "sil" for t in (a, b)], float)
    if not len(edges) or not len(ref):
        return err, classes
    later = np.min(np.abs(edges[None, :] - (ref + err)[:, None]), axis=1) <= np.min(
        np.abs(edges[None, :] - (ref - err)[:, None]), axis=1)
    return np.where(later, err, -err), classes


def by_class(signed: np.ndarray, classes: list[str]) -> dict:
    """Per reference phone class: the boundary summary, and the mean signed error (ms, + = later
    than the reference) of the phones' starts and of their ends — where the boundaries drift."""
    c = np.asarray(classes, dtype=object)
    first = np.arange(len(c)) % 2 == 0
    out = {}
    for k in sorted(set(classes)):
        mine = c == k
        out[k] = {**boundaries.summary(np.abs(signed[mine])),
                  "start_ms": round(1000 * float(np.mean(signed[mine & first])), 1),
                  "end_ms": round(1000 * float(np.mean(signed[mine & ~first])), 1)}
    return out


def boundary_summary(errors_s: np.ndarray) -> dict:
    """Share of boundaries within 20 and 50 ms and the mean |error| (ms) of |Δt| values (s)."""
    return boundaries.summary(errors_s)


def evaluate_reference(store: Store, reference, *, split: str | None = None, session: str | None = None,
                       tier: str | None = None) -> dict:
    """``avdb evaluate --labels --reference DIR``: the store's labels (self-labelled or not) against
    reference TextGrids ``DIR/<take>.TextGrid`` (or ``DIR/<session>/<take>.TextGrid``): boundaries
    within 20 / 50 ms and the mean boundary error, overall, per label source and per phone class of
    the reference (``by_class``, with the mean signed drift of the phones' starts and ends)."""
    import json
    from pathlib import Path

    from avdb.corpus.labels import read_textgrid
    from avdb.corpus.phones import avdb_phone
    from avdb.errors import InputError, StoreError

    ref = Path(reference)
    if not ref.is_dir():
        raise InputError(ref, "not a folder", fix="pass the folder holding the reference TextGrids")
    with store.connect() as conn:
        if session is not None and session not in (names := [r[1] for r in labels_io.sessions(conn)]):
            from avdb.wording import listing

            raise StoreError(f"--session {session}: no such session; there are: {listing(names) or 'none'}")
        info = labels_io.labelled_takes(conn, split=split, session=session)
        ph = labels_io.phones_with_source(conn, split=split, session=session)
    from avdb.store.frames_io import split_by_take

    labels = {k: (list(zip(map(str, ph["phone"][sl]), ph["start_s"][sl], ph["end_s"][sl])), str(ph["source"][sl][0]))
              for k, sl in split_by_take(ph["take_id"])}
    by_source: dict[str, list[np.ndarray]] = {}
    signed: list[np.ndarray] = []
    classes: list[str] = []
    missing_phones, ref_phones, scored = 0, 0, 0
    for k, name, sess, config in zip(info["id"], info["name"], info["session"], info["config_json"]):
        path = next((p for p in (ref / f"{name}.TextGrid", ref / str(sess) / f"{name}.TextGrid") if p.exists()), None)
        if path is None or int(k) not in labels:
            continue
        spec = json.loads(config)
        tier_name = tier or spec.get("phone_tier", "phones")
        rt = [(avdb_phone(iv.label, spec.get("phone_map", "")), iv.start_s, iv.end_s)     # as boundaries are scored
              for iv in read_textgrid(path).tier(tier_name)]
        mine, source = labels[int(k)]
        e, unmatched = matched_boundary_errors(mine, rt)
        by_source.setdefault(source, []).append(e)
        sgn, cls = signed_errors(mine, rt)
        signed.append(sgn)
        classes += cls
        missing_phones += unmatched
        ref_phones += sum(q[0] != "sil" for q in rt)
        scored += 1
    if not scored:
        raise StoreError(f"{ref}: no reference TextGrid matches a take of the store"
                         f"{' in split ' + split if split else ''} (expected {ref}/<take>.TextGrid)")
    allv = np.concatenate([e for es in by_source.values() for e in es])
    out = {"takes": scored, **boundary_summary(allv), "reference_phones": ref_phones,
           "unmatched_phones": missing_phones,
           "by_source": {src: boundary_summary(np.concatenate(es)) for src, es in sorted(by_source.items())},
           "by_class": by_class(np.concatenate(signed), classes)}
    return out
