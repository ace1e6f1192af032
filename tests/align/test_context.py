"""Context-dependent states (issue 30): a phone's first / last state shaped by its neighbours'
class, transcript graphs expanded so every path gets the right states, and the tying chosen by
the log-likelihood of held-out takes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from avdb.align.decode import NEG_INF, Graph, viterbi_graph
from avdb.align.flatstart import Accumulators, choose_contexts, tie, with_contexts
from avdb.align.graphs import text_graph
from avdb.align.model import ENTRY, EXIT, PhoneHMM, squares

PHONES = ["aa", "iy", "p", "sil", "t"]


def _hmm(rng, contexts: dict, D: int = 3) -> PhoneHMM:
    P, G = len(PHONES), 3 * len(PHONES) + len(contexts)
    return PhoneHMM(PHONES, np.ones((G, 1)), rng.normal(0, 1.5, (G, 1, D)), rng.uniform(0.5, 1.5, (G, 1, D)),
                    np.log(rng.uniform(0.4, 0.8, (P, 3))), np.log(rng.uniform(0.2, 0.6, (P, 3))), np.zeros((P, P)),
                    np.zeros(P), np.zeros(D), np.ones(D), contexts=contexts)


def _chain_score(hmm, emit_rows, seq, x_rows):
    """Best score of the linear chain of ``seq``'s context-dependent states."""
    rows = hmm.rows(seq).reshape(len(seq), 3)
    idx = [hmm.index(p) for p in seq]
    n = len(seq)
    arcs = np.full((n, n), NEG_INF)
    arcs[np.arange(n - 1), np.arange(1, n)] = 0.0
    start, final = np.full(n, NEG_INF), np.full(n, NEG_INF)
    start[0], final[-1] = 0.0, 0.0
    emit = emit_rows[:, rows]
    try:
        return viterbi_graph(emit, Graph(arcs, start, final, hmm.loop[idx], hmm.step[idx])).score
    except ValueError:
        return NEG_INF


def test_every_path_through_the_expanded_graph_gets_its_context_states():
    """The expanded transcript graph's best path scores what the best of its phone sequences scores
    as a chain of ``PhoneHMM.rows`` (pauses cost their arc weight), and its nodes' states are those rows."""
    rng = np.random.default_rng(4)
    P3 = 3 * len(PHONES)
    keys = [("iy", ENTRY, "bilabial"), ("iy", ENTRY, "alveolar"), ("p", EXIT, "front_vowel"),
            ("iy", EXIT, "silence"), ("iy", EXIT, "alveolar"), ("t", ENTRY, "front_vowel"), ("t", ENTRY, "silence"),
            ("t", EXIT, "open_vowel"), ("t", EXIT, "front_vowel"), ("sil", ENTRY, "front_vowel"),
            ("sil", EXIT, "alveolar"), ("aa", EXIT, "silence")]
    hmm = _hmm(rng, {k: P3 + j for j, k in enumerate(keys)})
    prons = [[["p", "iy"]], [["t", "aa"], ["t", "iy"]]]
    tg = text_graph(hmm, prons, optional_silence=-2.0)
    assert len(tg.labels) > 8                          # nodes with several neighbour contexts were copied
    for seed in range(6):                              # different emissions favour different paths
        _check_against_chains(hmm, tg, np.random.default_rng(seed).normal(0, 1.5, (24, 3)).astype(np.float32))


def _check_against_chains(hmm, tg, x):
    from avdb.align.model import logsumexp_components

    emit_rows = logsumexp_components(hmm.gaussians().scores(squares(x), np.arange(len(hmm.weights))))
    emit_rows = emit_rows.astype(np.float64)
    a = viterbi_graph(tg.emissions(hmm, squares(x)), tg.graph)
    best = NEG_INF
    for s0, s1, w2, s2 in itertools.product([0, 1], [0, 1], ["aa", "iy"], [0, 1]):
        seq = ["sil"] * s0 + ["p", "iy"] + ["sil"] * s1 + ["t", w2] + ["sil"] * s2
        best = max(best, _chain_score(hmm, emit_rows, seq, x) - 2.0 * s1)
    assert a.score == pytest.approx(best)
    path = [tg.models[int(n)] for n in a.nodes]
    np.testing.assert_array_equal(tg.rows[a.nodes].reshape(-1), hmm.rows(path))


def test_a_model_without_contexts_keeps_the_plain_graph():
    hmm = _hmm(np.random.default_rng(0), {})
    tg = text_graph(hmm, [[["p", "iy"]]], optional_silence=-2.0)
    assert tg.labels == ["sil", "p", "iy", "sil"]
    np.testing.assert_array_equal(tg.rows, np.array([[9, 10, 11], [6, 7, 8], [3, 4, 5], [9, 10, 11]]))


def test_a_context_seen_too_little_backs_off_to_its_phone():
    rng = np.random.default_rng(1)
    base = _hmm(rng, {})
    ex = with_contexts(base, [("iy", ENTRY, "bilabial"), ("iy", ENTRY, "alveolar")])
    G, M, D = ex.means.shape
    acc = Accumulators.zeros(G, M, D)
    rows = {k: r for k, r in ex.contexts.items()}
    for key, frames, mean in ((("iy", ENTRY, "bilabial"), 50.0, 2.0), (("iy", ENTRY, "alveolar"), 5.0, -2.0)):
        r = rows[key]
        acc.occ[r, 0] = frames
        acc.first[r, 0] = frames * mean
        acc.second[r, 0] = frames * (mean ** 2 + 0.25)
    m = tie(ex, acc, (ENTRY,), var_floor=0.01, min_occupancy=12.0)
    assert list(m.contexts) == [("iy", ENTRY, "bilabial")]                   # 5 frames: no state of its own
    np.testing.assert_allclose(m.means[m.contexts[("iy", ENTRY, "bilabial")], 0], 2.0)
    iy0 = 3 * PHONES.index("iy")
    np.testing.assert_allclose(m.means[iy0, 0], (50 * 2.0 - 5 * 2.0) / 55)  # the phone's state pools both
    assert m.rows(["t", "iy"])[3] == iy0 and m.rows(["p", "iy"])[3] == m.contexts[("iy", ENTRY, "bilabial")]
    assert tie(ex, acc, (), var_floor=0.01, min_occupancy=12.0).contexts == {}


def test_held_out_takes_choose_entry_states_when_the_vowel_onset_follows_the_consonant():
    """Takes 'p iy' and 't iy' whose vowel starts near its consonant: the tying with context-
    dependent entry states explains held-out takes better than the phones' own states."""
    rng = np.random.default_rng(7)
    centre = {"sil": (0.0, 0.0), "p": (3.0, 0.0), "t": (-3.0, 0.0), "iy": (0.0, 3.0)}
    hmm = _hmm(rng, {}, D=2)
    for p, c in centre.items():
        hmm.means[3 * PHONES.index(p):3 * PHONES.index(p) + 3, 0] = c
        hmm.variances[3 * PHONES.index(p):3 * PHONES.index(p) + 3, 0] = 0.5
    XX, seqs = [], []
    for i in range(40):
        c = "p" if i % 2 else "t"
        seq = ["sil", c, "iy", "sil"]
        frames = []
        for q in seq:
            for k in range(3):
                mu = np.array(centre[q])
                if q == "iy" and k == 0:
                    mu = mu + (1.5 if c == "p" else -1.5) * np.array([1.0, 0.0])
                frames.append(mu + rng.normal(0, 0.3, (4, 2)))
        XX.append(squares(np.vstack(frames).astype(np.float32)))
        seqs.append(seq)
    model, line, score = choose_contexts(hmm, XX, seqs, var_floor=0.01, min_occupancy=12.0)
    assert score["entry"] > score["none"] and score["entry+exit"] > score["none"]
    best = max(score, key=lambda k: score[k])
    assert best.startswith("entry") and best in line
    assert ("iy", ENTRY, "bilabial") in model.contexts and ("iy", ENTRY, "alveolar") in model.contexts
    bil = model.means[model.contexts[("iy", ENTRY, "bilabial")], 0]
    alv = model.means[model.contexts[("iy", ENTRY, "alveolar")], 0]
    assert bil[0] > 1.0 and alv[0] < -1.0          # one re-estimation from the shared state: most of the ±1.5


def test_the_e_step_gives_the_same_numbers_on_one_thread_or_two():
    from concurrent.futures import ThreadPoolExecutor

    from avdb.align.flatstart import accumulate

    rng = np.random.default_rng(3)
    hmm = _hmm(rng, {})
    seqs = [["sil", "p", "iy", "t", "sil"], ["sil", "t", "aa", "sil"], ["sil", "p", "aa", "sil"]] * 3
    XX = [squares(rng.normal(0, 1.5, (30 + 3 * i, 3)).astype(np.float32)) for i in range(len(seqs))]
    chains = [hmm.rows(q) for q in seqs]
    one = accumulate(hmm, XX, chains, range(len(XX)))
    with ThreadPoolExecutor(2) as pool:
        two = accumulate(hmm, XX, chains, range(len(XX)), pool=pool)
    for f in ("occ", "first", "second", "loops", "steps"):
        np.testing.assert_array_equal(getattr(one, f), getattr(two, f))
    assert one.log_p == two.log_p and one.frames == two.frames == sum(len(x) for x in XX)
