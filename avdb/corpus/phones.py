"""The corpora's own phone symbols mapped onto avdb's phone set (:mod:`avdb.phones`)."""

from __future__ import annotations

from avdb.phones import (  # noqa: F401  (re-exported for the readers)
    CLASS_OF,
    PHONE_CLASSES,
    SILENCE_LABELS,
    VOWEL_CLASSES,
    is_vowel,
    normalise_phone,
    phone_class,
)

# MOCHA-TIMIT (MRPA-style British symbols) → ARPAbet phones for the back-off classes.
MOCHA_TO_ARPABET = {
    "@": "ax", "@@": "er", "a": "ae", "aa": "aa", "ai": "ay", "au": "aw", "e": "eh", "e@": "eh",
    "ei": "ey", "h": "hh", "i": "ih", "i@": "ih", "ii": "iy", "o": "ao", "oi": "oy", "oo": "ao",
    "ou": "ow", "u": "uh", "u@": "uh", "uh": "ah", "uu": "uw", "breath": "sil", "sil": "sil",
}
# Wisconsin XRMB task labels → ARPAbet (its vowels are written as plain letters).
XRMB_TO_ARPABET = {"a": "aa", "i": "iy", "u": "uw", "e": "eh", "o": "ow", "sil": "sil", "sp": "sil"}


PHONE_MAPS: dict[str, dict[str, str]] = {"mocha": MOCHA_TO_ARPABET, "xrmb": XRMB_TO_ARPABET}


def corpus_phone(label: str, phone_map: str = "") -> str:
    """Normalised phone of a label, through a corpus's own symbol map first (``mocha``, ``xrmb``)."""
    table = PHONE_MAPS.get(phone_map)
    if table is not None:
        key = label.strip().lower()
        label = table.get(key, key)
    return normalise_phone(label)
