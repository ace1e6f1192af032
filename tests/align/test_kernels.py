"""The aligner's compiled kernels give their numpy oracles' numbers, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.align.decode import NEG_INF as NEG
from avdb.align.decode import Graph, viterbi_graph, viterbi_graph_numpy
from avdb.align.flatstart import forward_backward, forward_backward_numpy


@pytest.mark.parametrize("T, S, spread", [(1, 1, 8), (5, 3, 8), (40, 12, 8), (300, 90, 8), (300, 90, 400)])
def test_forward_backward_kernel_equals_the_numpy_oracle(T, S, spread):
    """Bit for bit, also where a frame's states differ by hundreds of nats (flat-start models)."""
    rng = np.random.default_rng(T + S)
    emit = rng.normal(-40, spread, (T, S))
    loop = np.log(rng.uniform(0.05, 0.95, S))
    step = np.log1p(-np.exp(loop))
    got, want = forward_backward(emit, loop, step), forward_backward_numpy(emit, loop, step)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_forward_backward_keeps_a_path_whose_probability_trails_by_more_than_float64_holds():
    """A path racing to the last state gains 100 nats a frame over frames 8–15 (800 nats: its rivals'
    forward probabilities fall below 1e-308 of it), then loses 300 a frame stuck there: the posteriors
    follow the path that wins in the end, as the numpy oracle does (probabilities renormalised per
    frame would have dropped the winner as 0)."""
    rng = np.random.default_rng(8)
    T, S = 60, 9
    emit = rng.normal(-20, 2, (T, S))
    emit[8:16, S - 1] += 100.0
    emit[16:, S - 1] -= 300.0
    emit[-1, S - 1] += 300.0
    loop = np.log(np.full(S, 0.7))
    step = np.log1p(-np.exp(loop))
    got, want = forward_backward(emit, loop, step), forward_backward_numpy(emit, loop, step)
    for g, w in zip(got, want):
        assert np.isfinite(g).all()
        np.testing.assert_array_equal(g, w)
    gamma = got[0]
    assert gamma[8:16, S - 1].max() < 1e-6 and gamma[-1, S - 1] == 1.0


def test_forward_backward_of_a_chain_longer_than_its_frames_has_no_path():
    rng = np.random.default_rng(1)
    emit = rng.normal(-10, 1, (4, 9))
    loop = np.log(np.full(9, 0.5))
    *_, log_p = forward_backward(emit, loop, loop)
    assert log_p <= NEG / 2 and log_p == forward_backward_numpy(emit, loop, loop)[3]


def _graph(rng, N, density):
    arcs = np.where(rng.random((N, N)) < density, np.log(rng.random((N, N))), NEG)
    start = np.where(rng.random(N) < 0.5, np.log(rng.random(N)), NEG)
    start[0] = 0.0
    final = np.where(rng.random(N) < 0.5, np.log(rng.random(N)), NEG)
    final[-1] = 0.0
    return Graph(arcs, start, final, np.log(rng.uniform(0.2, 0.8, (N, 3))), np.log(rng.uniform(0.2, 0.8, (N, 3))))


@pytest.mark.parametrize("N, T, density", [(1, 3, 1.0), (6, 30, 0.3), (40, 200, 1.0), (60, 400, 0.05)])
def test_graph_viterbi_kernel_equals_the_numpy_oracle(N, T, density):
    rng = np.random.default_rng(N * 7 + T)
    g = _graph(rng, N, density)
    emit = rng.normal(-30, 6, (T, N, 3))
    # integer-valued scores make ties common: the kernel must break them as numpy does
    for e in (emit, np.round(emit / 10)):
        a, b = viterbi_graph(e, g), viterbi_graph_numpy(e, g)
        assert a.score == b.score
        for f in ("nodes", "start", "end", "states"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_a_graph_too_long_for_its_frames_is_refused_by_both():
    g = Graph(np.array([[NEG, 0.0], [NEG, NEG]]), np.array([0.0, NEG]), np.array([NEG, 0.0]),
              np.log(np.full((2, 3), 0.5)), np.log(np.full((2, 3), 0.5)))
    emit = np.zeros((5, 2, 3))
    for f in (viterbi_graph, viterbi_graph_numpy):
        with pytest.raises(ValueError, match="no path"):
            f(emit, g)
    assert viterbi_graph(np.zeros((6, 2, 3)), g).nodes.tolist() == [0, 1]


def test_mixture_logsumexp_and_its_posteriors_equal_numpy():
    from avdb.align.kernels import mixture_logsumexp

    rng = np.random.default_rng(2)
    ll = rng.normal(-60, 30, (50, 7, 8)).astype(np.float32)
    ll[0, 0, 1:] = -1e30                               # a state with one live component
    want = np.logaddexp.reduce(ll.astype(np.float64), axis=-1)
    tot, resp = mixture_logsumexp(ll, posteriors=True)
    np.testing.assert_allclose(tot, want, rtol=1e-6)
    np.testing.assert_allclose(resp, np.exp(ll - want[..., None]), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(resp.sum(-1), 1.0, rtol=1e-6)
    np.testing.assert_array_equal(mixture_logsumexp(ll), tot)
