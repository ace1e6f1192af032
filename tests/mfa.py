"""Labels as the Montreal Forced Aligner's IPA models write them, made from ARPAbet ones (for the
tests that check IPA labels mean the same phones)."""

from __future__ import annotations


def as_mfa_ipa(label: str) -> str:
    """An ARPAbet label in MFA's IPA: silence as an empty pause, ``t`` as MFA's palatalised ``tʲ``,
    a phone without an IPA symbol of its own (ASCII in both sets) as it is."""
    from avdb.corpus.phones import IPA_TO_ARPABET, normalise_phone

    p = normalise_phone(label)
    if p == "sil":
        return ""
    ipa = [k for k, v in IPA_TO_ARPABET.items() if v == p and not k.isascii()]
    return (ipa[0] + "ʲ" if p == "t" else ipa[0]) if ipa else p
