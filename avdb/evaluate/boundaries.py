"""Phone boundary agreement, scored one way everywhere (issue 23).

The rule:
1. both label sets are mapped to avdb's phones: ARPAbet without stress (``AH0`` → ``ah``); the
   Montreal Forced Aligner's IPA phones mapped to ARPAbet (``ɑ`` → ``aa``, ``tʲ`` → ``t``,
   ``aj`` → ``ay`` …: :func:`avdb.corpus.phones.avdb_phone`, the map every label reader uses); ``sp``, ``sil``, ``spn``, pocketsphinx's ``SIL`` and fillers (``+NSN+``,
   ``[noise]``, ``<sil>`` …) and empty intervals (pauses) are silence, and neighbouring silences
   merge;
2. every reference phone that is not silence gives two boundaries, its start and its end;
3. each is scored by its distance to the nearest boundary (any interval edge, silences included)
   of the other set;
4. reported: the share within 20 ms and within 50 ms, the mean and median error (ms), overall
   and per phone class of the reference phone (the classes of ``avdb/corpus/phones.py``).

No matching of phone strings: a boundary the other set lacks costs its distance to the nearest
one it has, so a missing or extra phone is seen, and two label sets of different phone
inventories (IPA and ARPAbet) are compared on the same footing.
"""

from __future__ import annotations

import numpy as np

from avdb.corpus.phones import CLASS_OF, avdb_phone  # noqa: F401  (avdb_phone: re-exported)


def normalise_labels(labels, phone_map: str = "") -> list[tuple[str, float, float]]:
    """[(avdb phone, start_s, end_s)] of ``labels`` (``(label, start, end)`` tuples or objects
    with ``label``, ``start_s``, ``end_s``), in time order, neighbouring silences merged."""
    rows = []
    for q in labels:
        lab, a, b = (q.label, q.start_s, q.end_s) if hasattr(q, "label") else q
        rows.append((avdb_phone(str(lab), phone_map), float(a), float(b)))
    rows.sort(key=lambda r: r[1])
    out: list[tuple[str, float, float]] = []
    for p, a, b in rows:
        if out and p == "sil" and out[-1][0] == "sil":
            out[-1] = ("sil", out[-1][1], max(b, out[-1][2]))
        else:
            out.append((p, a, b))
    return out


def boundary_errors(labels, reference, *, labels_map: str = "", reference_map: str = ""
                    ) -> tuple[np.ndarray, list[str]]:
    """(|Δt| in s of the start and end of every non-silent phone of ``reference``, to the nearest
    boundary of ``labels``; the phone class of each) — the rule of the module docstring."""
    hyp, ref = normalise_labels(labels, labels_map), normalise_labels(reference, reference_map)
    edges = np.unique(np.array([t for _, a, b in hyp for t in (a, b)], float))
    times, classes = [], []
    for p, a, b in ref:
        if p != "sil":
            times += [a, b]
            classes += [CLASS_OF.get(p, p)] * 2
    t = np.array(times, float)
    if not len(edges):
        return np.full(len(t), np.inf), classes
    k = np.clip(np.searchsorted(edges, t), 1, len(edges) - 1) if len(edges) > 1 else np.zeros(len(t), int)
    err = np.abs(edges[k] - t)
    if len(edges) > 1:
        err = np.minimum(err, np.abs(edges[k - 1] - t))
    return err, classes


def summary(errors_s: np.ndarray) -> dict:
    """Share of boundaries within 20 and 50 ms, mean and median |error| (ms) of |Δt| values (s)."""
    e = np.asarray(errors_s, float)
    if not len(e):
        return {"boundaries": 0, "within_20ms": None, "within_50ms": None, "mean_ms": None, "median_ms": None}
    return {"boundaries": int(len(e)), "within_20ms": round(float(np.mean(e <= 0.02 + 1e-9)), 4),
            "within_50ms": round(float(np.mean(e <= 0.05 + 1e-9)), 4), "mean_ms": round(1000 * float(e.mean()), 2),
            "median_ms": round(1000 * float(np.median(e)), 2)}


def score_boundaries(labels, reference, *, labels_map: str = "", reference_map: str = "") -> dict:
    """:func:`summary` of :func:`boundary_errors`, overall and ``by_class`` (reference phone class)."""
    err, classes = boundary_errors(labels, reference, labels_map=labels_map, reference_map=reference_map)
    return summary_by_class(err, classes)


def summary_by_class(errors_s: np.ndarray, classes: list[str]) -> dict:
    """:func:`summary` overall, plus ``by_class``: the same per phone class."""
    e, c = np.asarray(errors_s, float), np.asarray(classes, dtype=object)
    return {**summary(e), "by_class": {k: summary(e[c == k]) for k in sorted(set(classes))}}
