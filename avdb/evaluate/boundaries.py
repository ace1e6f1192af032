"""Phone boundary agreement, scored one way everywhere (issue 23).

The rule:
1. both label sets are mapped to avdb's phones: ARPAbet without stress (``AH0`` → ``ah``); the
   Montreal Forced Aligner's IPA phones mapped to ARPAbet (``ɑ`` → ``aa``, ``tʲ`` → ``t``,
   ``aj`` → ``ay`` …); ``sp``, ``sil``, ``spn``, pocketsphinx's ``SIL`` and fillers (``+NSN+``,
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

import unicodedata

import numpy as np

from avdb.corpus.phones import CLASS_OF, corpus_phone

# Montreal Forced Aligner (english_us_mfa / english_mfa) IPA → ARPAbet, after diacritics are
# stripped (see :func:`ipa_base`). Flaps count as the stop they stand for (ARPAbet's ``dx`` is
# not among avdb's phones); palatal stops are velar in ARPAbet.
IPA_TO_ARPABET: dict[str, str] = {
    "p": "p", "b": "b", "t": "t", "d": "d", "k": "k", "g": "g", "ɡ": "g", "c": "k", "ɟ": "g",
    "ʔ": "t", "ɾ": "t", "ɾ̃": "n", "tʃ": "ch", "dʒ": "jh", "f": "f", "v": "v", "θ": "th", "ð": "dh",
    "s": "s", "z": "z", "ʃ": "sh", "ʒ": "zh", "h": "hh", "ç": "hh", "m": "m", "ɱ": "m", "n": "n",
    "ɲ": "n", "ŋ": "ng", "l": "l", "ɫ": "l", "ʎ": "l", "ɹ": "r", "ɻ": "r", "r": "r", "w": "w",
    "ʍ": "w", "j": "y",
    "i": "iy", "ɪ": "ih", "e": "ey", "ej": "ey", "eɪ": "ey", "ɛ": "eh", "æ": "ae", "a": "aa",
    "aj": "ay", "aɪ": "ay", "aw": "aw", "aʊ": "aw", "ɑ": "aa", "ɒ": "ao", "ɔ": "ao", "ɔj": "oy",
    "ɔɪ": "oy", "o": "ow", "ow": "ow", "oʊ": "ow", "əʊ": "ow", "ʊ": "uh", "u": "uw", "ʉ": "uw",
    "ə": "ah", "ʌ": "ah", "ɐ": "ah", "ɚ": "er", "ɝ": "er", "ɜ": "er", "ɵ": "ow", "ɨ": "ih",
}
_MODIFIERS = set("ʰʲʷˠˤːˑ̩̯̪̥̃̚ʼ")      # aspiration, palatalisation, length, syllabicity, nasalisation …
FILLERS = frozenset({"spn", "+nsn+", "+spn+", "[noise]", "[speech]", "[laughter]", "<s>", "</s>", "(null)",
                     "<eps>", "<unk>", "noise", "breath", "lg", "ns", "br", "cg", "ls", "sl"})


def ipa_base(label: str) -> str:
    """``label`` in NFD with diacritics and length marks removed (``tʲ`` → ``t``, ``ɑː`` → ``ɑ``)."""
    return "".join(c for c in unicodedata.normalize("NFD", label) if c not in _MODIFIERS
                   and not unicodedata.combining(c))


def avdb_phone(label: str, phone_map: str = "") -> str:
    """avdb's phone for a label of any of the sets above (``phone_map`` as in
    :func:`avdb.corpus.phones.corpus_phone`: ``mocha``, ``xrmb``, or none). ASCII labels are
    ARPAbet (or the corpus's own symbols) unless ARPAbet lacks them (MFA's ``i``, ``j``, ``aj`` …)."""
    raw = unicodedata.normalize("NFC", label).strip()
    low = raw.lower()
    if low in FILLERS or (len(low) > 1 and low[0] == "+" and low[-1] == "+"):
        return "sil"
    if raw.isascii():
        p = corpus_phone(raw, phone_map)
        return p if p in CLASS_OF or phone_map else IPA_TO_ARPABET.get(p, p)
    if raw in IPA_TO_ARPABET:
        return IPA_TO_ARPABET[raw]
    base = ipa_base(raw)
    return IPA_TO_ARPABET.get(base, base.lower())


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
