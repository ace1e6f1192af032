"""The demo generator's speaking rate: a second talker with other timing (issue 30)."""

from __future__ import annotations

import numpy as np

from avdb.corpus.demo import DemoConfig, generate_corpus
from avdb.corpus.labels import read_textgrid


def _phones(folder, take):
    return [(iv.label, iv.end_s - iv.start_s) for iv in read_textgrid(folder / f"{take}.TextGrid").tier("phones")]


def test_a_faster_talker_says_the_same_phones_in_proportionally_less_time(tmp_path):
    cfg = DemoConfig(sentences=1, reps=1, test_sentences=0, seed=4)
    slow = generate_corpus(tmp_path / "a", cfg)
    fast = generate_corpus(tmp_path / "b", DemoConfig(sentences=1, reps=1, test_sentences=0, seed=4, speaking_rate=1.25))
    a, b = _phones(slow, "s001_r1"), _phones(fast, "s001_r1")
    assert [p for p, _ in a] == [p for p, _ in b]
    speech = [i for i, (p, _) in enumerate(a) if p != "sil"]
    pauses = [i for i, (p, _) in enumerate(a) if p == "sil"]
    np.testing.assert_allclose([b[i][1] for i in speech], [a[i][1] / 1.25 for i in speech], atol=2e-5)
    np.testing.assert_allclose([b[i][1] for i in pauses], [a[i][1] for i in pauses], atol=2e-5)
