"""Boundary agreement: one rule for every comparison of two label sets (issue 23)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.corpus.labels import Interval
from avdb.corpus.phones import CLASS_OF
from avdb.evaluate.boundaries import avdb_phone, boundary_errors, normalise_labels, score_boundaries
from tests.conftest import REAL

REF = [("sil", 0.0, 0.2), ("DH", 0.2, 0.3), ("AH0", 0.3, 0.4), ("B", 0.4, 0.5), ("ER1", 0.5, 0.65),
       ("sp", 0.65, 0.7), ("sil", 0.7, 0.9)]


def shifted(labels, dt):
    return [(p, a + dt if a > 0 else a, b + dt if b < 0.9 else b) for p, a, b in labels]


def test_mfa_ipa_arpabet_and_the_silences_map_onto_avdb_phones():
    ipa = ["m", "ɑ", "n", "tʲ", "ɹ", "i", "ɒ", "ɫ", "f", "s", "t", "ə", "l", "aj", "ɚ", "kʰ", "ɛː", "j", "ej", "ʉː",
           "dʒ", "m̩", "ɾ"]
    assert [avdb_phone(p) for p in ipa] == ["m", "aa", "n", "t", "r", "iy", "ao", "l", "f", "s", "t", "ah", "l", "ay",
                                            "er", "k", "eh", "y", "ey", "uw", "jh", "m", "t"]
    assert [avdb_phone(p) for p in ("AH0", "ER1", "aw", "ow", "NG")] == ["ah", "er", "aw", "ow", "ng"]
    assert {avdb_phone(p) for p in ("sp", "sil", "", "spn", "SIL", "+NSN+", "<sil>", "[noise]", "pau")} == {"sil"}


def test_identical_labels_agree_exactly_and_each_speech_phone_gives_two_boundaries():
    s = score_boundaries(REF, REF)
    assert s["boundaries"] == 8 and s["within_20ms"] == 1.0 and s["mean_ms"] == 0.0
    assert set(s["by_class"]) == {"dental", "open_vowel", "bilabial", "central_vowel"}
    assert s["by_class"]["bilabial"]["boundaries"] == 2


def test_a_30_ms_shift_is_outside_20_ms_and_inside_50_ms():
    s = score_boundaries(shifted(REF, 0.03), REF)
    assert s["within_20ms"] == 0.0 and s["within_50ms"] == 1.0 and s["mean_ms"] == pytest.approx(30.0)


def test_a_missing_phone_costs_the_distance_to_the_nearest_boundary_and_pauses_merge():
    hyp = [("sil", 0.0, 0.2), ("dh", 0.2, 0.4), ("b", 0.4, 0.5), ("er", 0.5, 0.65), ("sil", 0.65, 0.9)]
    err, classes = boundary_errors(hyp, REF)
    assert len(err) == 8 and classes[2] == "open_vowel"
    assert err[2] == pytest.approx(0.1) and err[3] == pytest.approx(0.0)        # ah's edges: 0.3 → 0.2 or 0.4
    # sp + sil of the reference is one pause: the boundary between them is nobody's
    assert [p for p, _, _ in normalise_labels(REF)][-1] == "sil" and len(normalise_labels(REF)) == 6


def test_intervals_and_tuples_score_alike_and_evaluate_labels_uses_the_rule():
    from avdb.evaluate.labels import boundary_errors as labels_errors

    ivs = [Interval(a, b, p) for p, a, b in shifted(REF, 0.01)]
    e = labels_errors(ivs, REF)
    assert np.allclose(e, boundary_errors(shifted(REF, 0.01), REF)[0]) and len(e) == 8


@pytest.mark.skipif(not (REAL.parent / "voices" / "mfa_michael.mfa.TextGrid").exists(),
                    reason="../shared/data/voices is not present")
def test_every_mfa_phone_of_the_shared_textgrid_is_an_avdb_phone():
    from avdb.corpus.labels import read_textgrid

    tier = read_textgrid(REAL.parent / "voices" / "mfa_michael.mfa.TextGrid").tier("phones")
    phones = [p for p, _, _ in normalise_labels(tier)]
    assert all(p in CLASS_OF for p in phones)
    assert phones[:8] == ["m", "aa", "n", "t", "r", "iy", "ao", "l"]       # montreal
