"""Phone normalisation and the default ARPAbet phone-class map used for back-off.

``normalise_phone("AH0") == "ah"``; silences (``sil``, ``sp``, ``pau``, empty) become ``sil``.
Classes group phones by what the lips and jaw do (place of articulation for consonants, rounding
and openness for vowels), so that a phone the corpus lacks backs off to one that looks alike.
"""

from __future__ import annotations

import re

SILENCE_LABELS = frozenset({"", "sil", "sp", "pau", "#", "silence", "h#", "<sil>"})

PHONE_CLASSES: dict[str, tuple[str, ...]] = {
    "silence": ("sil",),
    "bilabial": ("p", "b", "m"),
    "labiodental": ("f", "v"),
    "dental": ("th", "dh"),
    "alveolar": ("t", "d", "n", "s", "z", "l"),
    "postalveolar": ("sh", "zh", "ch", "jh", "r"),
    "palatal": ("y",),
    "labiovelar": ("w",),
    "velar": ("k", "g", "ng"),
    "glottal": ("hh",),
    "rounded_vowel": ("uw", "uh", "ow", "ao", "oy"),
    "open_vowel": ("aa", "ae", "ah", "aw", "ay"),
    "front_vowel": ("iy", "ih", "eh", "ey"),
    "central_vowel": ("er", "ax", "axr", "ix", "ux"),
}
CLASS_OF: dict[str, str] = {p: c for c, ps in PHONE_CLASSES.items() for p in ps}
VOWEL_CLASSES = frozenset({"rounded_vowel", "open_vowel", "front_vowel", "central_vowel"})

_STRESS = re.compile(r"[0-9]+$")


def normalise_phone(label: str) -> str:
    """Lower case, ARPAbet stress digits stripped, silences → ``sil``."""
    p = _STRESS.sub("", label.strip().lower())
    return "sil" if p in SILENCE_LABELS else p


def phone_class(phone: str) -> str:
    """The back-off class of a normalised phone; unknown phones are their own class."""
    return CLASS_OF.get(phone, phone)


def is_vowel(phone: str) -> bool:
    return phone_class(phone) in VOWEL_CLASSES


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
