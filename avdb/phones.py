"""The phone set (ARPAbet without stress, ``sil``), its normalisation and the phone classes used
for back-off and viseme context. At the bottom of the house: every layer may import it.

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
