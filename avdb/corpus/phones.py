"""The corpora's own phone symbols mapped onto avdb's phone set (:mod:`avdb.phones`): ARPAbet as
it is, MOCHA and XRMB by their tables, and the Montreal Forced Aligner's IPA phones (:func:`avdb_phone`:
the one map for a label of unknown set, used by import, ``synth --labels`` and boundary scoring)."""

from __future__ import annotations

import unicodedata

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
FILLERS = frozenset({"+nsn+", "[noise]", "[speech]", "[laughter]", "<s>", "</s>", "(null)",
                     "<eps>", "<unk>", "noise", "breath", "lg", "ns", "br", "cg", "ls", "sl"})
SPOKEN_NOISE = frozenset({"spn", "+spn+"})    # MFA's / Kaldi's phone of an out-of-vocabulary word: speech


def ipa_base(label: str) -> str:
    """``label`` in NFD with diacritics and length marks removed (``tʲ`` → ``t``, ``ɑː`` → ``ɑ``)."""
    return "".join(c for c in unicodedata.normalize("NFD", label) if c not in _MODIFIERS
                   and not unicodedata.combining(c))


def avdb_phone(label: str, phone_map: str = "", *, spoken_noise: str = "sil") -> str:
    """avdb's phone for a label of any of the sets above (``phone_map`` as in
    :func:`corpus_phone`: ``mocha``, ``xrmb``, or none). ASCII labels are
    ARPAbet (or the corpus's own symbols) unless ARPAbet lacks them (MFA's ``i``, ``j``, ``aj`` …).

    spoken_noise : what ``spn`` (a word the aligner could not spell: the mouth moves) becomes —
    silence for boundary scoring (the default), ``"spn"`` (a phone of its own, backed off as one)
    where units are made or chosen: import, self-labelling, synthesis."""
    raw = unicodedata.normalize("NFC", str(label)).strip()
    low = raw.lower()
    if low in SPOKEN_NOISE:
        return spoken_noise
    if low in FILLERS or (len(low) > 1 and low[0] == "+" and low[-1] == "+"):
        return "sil"
    if raw.isascii():
        p = corpus_phone(raw, phone_map)
        return p if p in CLASS_OF or phone_map else IPA_TO_ARPABET.get(p, p)
    if raw in IPA_TO_ARPABET:
        return IPA_TO_ARPABET[raw]
    base = ipa_base(raw)
    return IPA_TO_ARPABET.get(base, base.lower())
