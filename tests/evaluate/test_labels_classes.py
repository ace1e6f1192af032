"""``avdb evaluate --labels --reference``: where the boundaries drift, per phone class (issue 30)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.evaluate.labels import by_class, signed_errors

REFERENCE = [("sil", 0.0, 0.2), ("HH", 0.2, 0.3), ("AA1", 0.3, 0.5), ("T", 0.5, 0.6), ("sil", 0.6, 0.9)]


def test_signed_errors_say_which_side_of_the_reference_a_boundary_lies():
    labels = [("sil", 0.0, 0.18), ("hh", 0.18, 0.325), ("aa", 0.325, 0.505), ("t", 0.505, 0.6), ("sil", 0.6, 0.9)]
    err, classes = signed_errors(labels, REFERENCE)
    # hh starts 20 ms early and ends 25 ms late; aa's end (t's start) 5 ms late; t's end exact
    np.testing.assert_allclose(err, [-0.02, 0.025, 0.025, 0.005, 0.005, 0.0], atol=1e-9)
    assert classes == ["glottal", "glottal", "open_vowel", "open_vowel", "alveolar", "alveolar"]


def test_per_class_drift_separates_starts_from_ends():
    labels = [("sil", 0.0, 0.18), ("hh", 0.18, 0.325), ("aa", 0.325, 0.505), ("t", 0.505, 0.6), ("sil", 0.6, 0.9)]
    res = by_class(*signed_errors(labels, REFERENCE))
    assert set(res) == {"glottal", "open_vowel", "alveolar"}
    g = res["glottal"]
    assert (g["start_ms"], g["end_ms"]) == (pytest.approx(-20.0), pytest.approx(25.0))   # a mean would hide it
    assert g["boundaries"] == 2 and g["within_20ms"] == 0.5
    assert res["alveolar"]["start_ms"] == pytest.approx(5.0) and res["alveolar"]["end_ms"] == pytest.approx(0.0)
