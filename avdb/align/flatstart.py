"""Training phone HMMs from transcripts alone (a flat start, as HTK's HCompV/HERest/HHEd/HVite).

1. Uniform segmentation: each utterance's phone sequence (silence, the words' first
   pronunciations, silence) cut into 3 · n equal state segments; single-Gaussian state models from
   those frames. Takes with phone labels (a mixed session) are segmented by their labels instead,
   and the phones they cover are seeded from them alone. Takes with a seed (another aligner's
   phones, ``Utterance.seed``) are segmented by it instead of uniformly, and are then re-estimated
   and realigned like every transcript-only take.
2. Embedded re-estimation: Baum-Welch over each whole utterance's composed left-to-right model
   (forward–backward, log domain), accumulating state and mixture-component occupancies
   γ_t(s, m), first and second moments, and transition counts for every phone at once:
       μ = Σ γ x / Σ γ,  σ² = Σ γ x² / Σ γ − μ²  (floored),  w_m = Σ_t γ(s, m) / Σ_t γ(s).
3. Viterbi realignment through the transcript graph (optional pauses between words, alternative
   pronunciations) picks each utterance's phone sequence for the next passes.
4. Mixture splitting: the heaviest Gaussian of a state is split in two (means μ ± 0.2 σ).
The step order is :class:`avdb.config.SelfLabelConfig`'s ``schedule``. Arrays in, a
:class:`PhoneHMM` out; no I/O.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from avdb.align.decode import NEG_INF, viterbi_graph
from avdb.align.graphs import text_graph
from avdb.align.model import ENTRY, EXIT, PhoneHMM, bigram, context_of, flat_states, squares
from avdb.config import SelfLabelConfig


@dataclass
class Utterance:
    """One take to train on: features [T, D], the pronunciations of its words (alternatives, as
    normalised phones), and for a labelled take its phones with frame spans."""

    name: str
    feats: np.ndarray
    prons: list[list[list[str]]]
    labelled: list[tuple[str, int, int]] | None = None
    speech: tuple[int, int] | None = None     # first and last + 1 frame of speech (energy), if known
    seed: list[tuple[str, int, int]] | None = None   # another aligner's phones with frame spans: the initial
                                                     # segmentation instead of the uniform one (still realigned)

    def first_sequence(self) -> list[str]:
        if self.labelled is not None:
            return [p for p, _, _ in self.labelled]
        if self.seed is not None:
            return [p for p, _, _ in self.seed]
        return ["sil"] + [p for alts in self.prons for p in alts[0]] + ["sil"]


def forward_backward(emit: np.ndarray, loop: np.ndarray, step: np.ndarray):
    """Posteriors of a left-to-right chain that starts in state 0 and ends in state S−1.

    ``emit`` [T, S] log emissions, ``loop``/``step`` [S] log self-loop / forward probabilities.
    Returns (γ [T, S] state occupancies, expected self-loop counts [S], expected forward counts
    [S] (the last state's exit counts 1), log P(X)). The recursions over frames run compiled
    (:mod:`avdb.align.kernels`); :func:`forward_backward_numpy` is the same in numpy (the oracle).
    They stay in the log domain: scaled recursions (probabilities renormalised per frame) were
    measured to lose the path on flat-start models, whose states' forward probabilities within
    a frame can differ by more than float64 holds (10^308) and later trade places."""
    from avdb.align.kernels import chain_forward_backward

    return chain_forward_backward(emit, loop, step)


def forward_backward_numpy(emit: np.ndarray, loop: np.ndarray, step: np.ndarray):
    """:func:`forward_backward` with the recursions in numpy (the kernels' test oracle)."""
    T, S = emit.shape
    alpha = np.full((T, S), NEG_INF)
    alpha[0, 0] = emit[0, 0]
    move = np.full(S, NEG_INF)
    for t in range(1, T):
        prev = alpha[t - 1]
        move[1:] = prev[:-1] + step[:-1]
        alpha[t] = np.logaddexp(prev + loop, move) + emit[t]
    beta = np.full((T, S), NEG_INF)
    beta[T - 1, S - 1] = 0.0
    move = np.full(S, NEG_INF)
    for t in range(T - 2, -1, -1):
        nxt = emit[t + 1] + beta[t + 1]
        move[:-1] = step[:-1] + nxt[1:]
        beta[t] = np.logaddexp(loop + nxt, move)
    return _posteriors(alpha, beta, emit, loop, step)


def _posteriors(alpha, beta, emit, loop, step):
    """(γ, expected self-loops, expected forward moves, log P(X)) from α and β."""
    T, S = emit.shape
    log_p = float(alpha[T - 1, S - 1])
    gamma = np.exp(np.minimum(alpha + beta - log_p, 0.0))
    nxt = emit[1:] + beta[1:]                                          # [T-1, S]
    xi_loop = np.exp(alpha[:-1] + loop + nxt - log_p).sum(0)
    xi_step = np.ones(S)
    xi_step[:-1] = np.exp(alpha[:-1, :-1] + step[:-1] + nxt[:, 1:] - log_p).sum(0)
    return gamma, xi_loop, xi_step, log_p


@dataclass
class Accumulators:
    """Sufficient statistics of one re-estimation pass over G = 3 · P states with M components."""

    occ: np.ndarray      # [G, M]
    first: np.ndarray    # [G, M, D]
    second: np.ndarray   # [G, M, D]
    loops: np.ndarray    # [G]
    steps: np.ndarray    # [G]
    log_p: float = 0.0
    frames: int = 0
    skipped: int = 0

    @classmethod
    def zeros(cls, G: int, M: int, D: int) -> Accumulators:
        return cls(np.zeros((G, M)), np.zeros((G, M, D)), np.zeros((G, M, D)), np.zeros(G), np.zeros(G))

    def merged(self, other: Accumulators) -> Accumulators:
        return Accumulators(self.occ + other.occ, self.first + other.first, self.second + other.second,
                            self.loops + other.loops, self.steps + other.steps, self.log_p + other.log_p,
                            self.frames + other.frames, self.skipped + other.skipped)

    def add(self, states: np.ndarray, post: np.ndarray, xx: np.ndarray) -> None:
        """Add component posteriors ``post`` [T, U, M] of the distinct global ``states`` [U] for
        frames ``xx`` = [x², x] [T, 2D] (:func:`avdb.align.model.squares`)."""
        T, U, M = post.shape
        D = xx.shape[1] // 2
        stats = (post.reshape(T, U * M).T @ xx).reshape(U, M, 2 * D)
        self.occ[states] += post.sum(0, dtype=np.float64)
        self.second[states] += stats[..., :D]
        self.first[states] += stats[..., D:]


def state_ids(hmm: PhoneHMM, seq: list[str]) -> np.ndarray:
    """Rows [3 · len(seq)] of the states of a phone sequence (:meth:`PhoneHMM.rows`)."""
    return hmm.rows(seq)


def chain_posteriors(hmm: PhoneHMM, xx: np.ndarray, g: np.ndarray):
    """E step of one utterance whose chain visits global states ``g`` [S] (a state may recur):
    (distinct states [U], component posteriors [T, U, M] summed over the state's visits,
    expected self-loops [S], expected forward moves [S], log P(X)) — posteriors None when no path."""
    uniq, inv = np.unique(g, return_inverse=True)
    from avdb.align.kernels import mixture_logsumexp

    comp = hmm.gaussians().scores(xx, uniq)                                   # [T, U, M]
    tot, resp = mixture_logsumexp(comp, posteriors=True)                      # [T, U], [T, U, M]
    pg = hmm.parent()[g] if hmm.contexts else g
    loop, step = hmm.loop.reshape(-1)[pg], hmm.step.reshape(-1)[pg]
    gamma, xl, xs, log_p = forward_backward(tot[:, inv], loop, step)
    if log_p <= NEG_INF / 2:
        return uniq, None, xl, xs, log_p
    merge = (inv[:, None] == np.arange(len(uniq))[None, :]).astype(np.float64)  # [S, U] one-hot
    post = (gamma @ merge)[..., None] * resp
    return uniq, post, xl, xs, log_p


def accumulate(hmm: PhoneHMM, XX: list[np.ndarray], chains: Sequence[np.ndarray | None], which, *, pool=None) -> Accumulators:
    """E step over the utterances ``which`` (indices into ``XX`` [x², x] of standardised features and
    ``chains``, their state rows; None only outside ``which``): two interleaved halves, on ``pool``'s threads when given, summed in
    a fixed order (the numbers do not depend on the threads)."""
    G, M, D = hmm.means.shape
    which = list(which)

    def run(part: list[int]) -> Accumulators:
        acc = Accumulators.zeros(G, M, D)
        for i in part:
            xx, g = XX[i], chains[i]
            assert g is not None, f"utterance {i} has no state chain"
            if len(xx) < len(g):
                acc.skipped += 1
                continue
            uniq, post, xl, xs, log_p = chain_posteriors(hmm, xx, g)
            if post is None:
                acc.skipped += 1
                continue
            acc.add(uniq, post, xx)
            np.add.at(acc.loops, g, xl)
            np.add.at(acc.steps, g, xs)
            acc.log_p += log_p
            acc.frames += len(xx)
        return acc

    parts = [which[0::2], which[1::2]]
    a, b = pool.map(run, parts) if pool is not None else map(run, parts)
    return a.merged(b)


def em_pass(hmm: PhoneHMM, XX: list[np.ndarray], seqs: list[list[str]], *, pool=None) -> Accumulators:
    """One embedded re-estimation pass (E step) over every utterance (``XX``: [x², x] of the
    standardised features, :func:`avdb.align.model.squares`)."""
    return accumulate(hmm, XX, [hmm.rows(q) for q in seqs], range(len(XX)), pool=pool)


def m_step(hmm: PhoneHMM, acc: Accumulators, *, var_floor: float, min_occupancy: float) -> PhoneHMM:
    """Re-estimated parameters (M step); Gaussians with too little data keep their old values."""
    W, MU, VAR = hmm.weights.copy(), hmm.means.copy(), hmm.variances.copy()
    ok = acc.occ >= min_occupancy                                              # [G, M]
    n = np.maximum(acc.occ, 1e-12)[..., None]
    mu = acc.first / n
    var = np.maximum(acc.second / n - mu * mu, var_floor)
    MU[ok], VAR[ok] = mu[ok], var[ok]
    live = acc.occ.sum(1) >= min_occupancy
    w = acc.occ / np.maximum(acc.occ.sum(1, keepdims=True), 1e-12)
    W[live] = np.where(hmm.weights[live] > 0, np.maximum(w[live], 1e-5), 0.0)
    W[live] /= W[live].sum(1, keepdims=True)
    P3 = hmm.loop.size                         # transitions are per phone state: a context row's count for its phone's
    loops = np.bincount(hmm.parent(), acc.loops, minlength=P3) if hmm.contexts else acc.loops
    steps = np.bincount(hmm.parent(), acc.steps, minlength=P3) if hmm.contexts else acc.steps
    tot = loops + steps
    p_stay = np.where(tot > 0, loops / np.maximum(tot, 1e-12), np.exp(hmm.loop.reshape(-1)))
    p_stay = np.clip(p_stay, 0.05, 0.95).reshape(-1, 3)
    return PhoneHMM(hmm.phones, W, MU, VAR, np.log(p_stay), np.log1p(-p_stay), hmm.bigram, hmm.initial,
                    hmm.feat_mean, hmm.feat_std, contexts=dict(hmm.contexts))


def split_mixtures(hmm: PhoneHMM, target: int, occ: np.ndarray, *, min_occupancy: float) -> PhoneHMM:
    """Split the heaviest Gaussian of every state (means ± 0.2 σ, weight halved) until ``target``
    live components, while a component keeps ≥ 2 · ``min_occupancy`` frames (``occ`` [G, M] from
    the last pass)."""
    G, M, D = hmm.means.shape
    if target <= M:
        return hmm
    W = np.zeros((G, target))
    MU = np.repeat(hmm.means[:, :1], target, axis=1)
    VAR = np.ones((G, target, D))
    W[:, :M], MU[:, :M], VAR[:, :M] = hmm.weights, hmm.means, hmm.variances
    frames = occ.sum(1)
    for g in range(G):
        live = int((W[g] > 0).sum())
        while live < target:
            j = int(np.argmax(W[g]))
            if W[g, j] * frames[g] < 2 * min_occupancy:
                break
            sd = np.sqrt(VAR[g, j])
            W[g, j] /= 2
            W[g, live], MU[g, live], VAR[g, live] = W[g, j], MU[g, j] + 0.2 * sd, VAR[g, j]
            MU[g, j] = MU[g, j] - 0.2 * sd
            live += 1
    return PhoneHMM(hmm.phones, W, MU, VAR, hmm.loop, hmm.step, hmm.bigram, hmm.initial,
                    hmm.feat_mean, hmm.feat_std, contexts=dict(hmm.contexts))


THREADS = 2          # the E step's two halves and the realignments run on two threads (numba and BLAS release the GIL)
HELD_OUT = 5          # one take in HELD_OUT (in session order) is held out while context models are chosen
TYINGS = {"none": (), "entry": (ENTRY,), "exit": (EXIT,), "entry+exit": (ENTRY, EXIT)}


def context_keys(seqs: list[list[str]]) -> list[tuple[str, int, str]]:
    """Every (phone, ENTRY, previous phone's class) and (phone, EXIT, next phone's class) in ``seqs``."""
    edge = context_of("sil")
    keys = set()
    for q in seqs:
        ctx = [context_of(p) for p in q]
        for i, p in enumerate(q):
            keys.add((p, ENTRY, ctx[i - 1] if i else edge))
            keys.add((p, EXIT, ctx[i + 1] if i + 1 < len(q) else edge))
    return sorted(keys)


def with_contexts(hmm: PhoneHMM, keys: list[tuple[str, int, str]]) -> PhoneHMM:
    """``hmm`` (phone states only) with a row per context key, each a copy of its phone's state."""
    P3 = 3 * len(hmm.phones)
    parent = np.r_[np.arange(P3), [hmm.index(p) * 3 + k for p, k, _ in keys]].astype(np.int64)
    return PhoneHMM(hmm.phones, hmm.weights[parent], hmm.means[parent], hmm.variances[parent], hmm.loop, hmm.step,
                    hmm.bigram, hmm.initial, hmm.feat_mean, hmm.feat_std,
                    contexts={key: P3 + j for j, key in enumerate(keys)})


def tie(expanded: PhoneHMM, acc: Accumulators, kinds, *, var_floor: float, min_occupancy: float) -> PhoneHMM:
    """One tying of ``expanded``'s context rows, re-estimated from ``acc`` (its statistics): the
    context rows of the state ``kinds`` (ENTRY, EXIT) seen for ≥ ``min_occupancy`` frames keep their
    own statistics; every phone state gets all its contexts' statistics (the back-off for the rest)."""
    P3 = 3 * len(expanded.phones)
    par = expanded.parent()
    occ = acc.occ.sum(1)
    keep = [(key, row) for key, row in sorted(expanded.contexts.items(), key=lambda kv: kv[1])
            if key[1] in kinds and occ[row] >= min_occupancy]
    rows = np.r_[np.arange(P3), [row for _, row in keep]].astype(np.int64)

    def pooled(a: np.ndarray) -> np.ndarray:
        out = np.zeros((P3,) + a.shape[1:])
        np.add.at(out, par, a)
        return np.concatenate([out, a[rows[P3:]]])

    stats = Accumulators(pooled(acc.occ), pooled(acc.first), pooled(acc.second), pooled(acc.loops) * (rows < P3),
                         pooled(acc.steps) * (rows < P3), acc.log_p, acc.frames, acc.skipped)
    base = PhoneHMM(expanded.phones, expanded.weights[rows], expanded.means[rows], expanded.variances[rows],
                    expanded.loop, expanded.step, expanded.bigram, expanded.initial, expanded.feat_mean,
                    expanded.feat_std, contexts={key: P3 + j for j, (key, _) in enumerate(keep)})
    return m_step(base, stats, var_floor=var_floor, min_occupancy=min_occupancy)


def choose_contexts(hmm: PhoneHMM, XX: list[np.ndarray], seqs: list[list[str]], *, var_floor: float,
                    min_occupancy: float, pool=None) -> tuple[PhoneHMM, str, dict]:
    """Context-dependent entry / exit states (by the neighbour's phone class), the tying chosen by
    the log-likelihood of held-out takes: one E step of ``hmm`` with every context split off gives
    each tying of :data:`TYINGS` its re-estimated model from the other takes; the tying whose model
    explains one take in :data:`HELD_OUT` best is re-estimated from all of them. Returns (model, a
    line saying what was chosen, held-out log-likelihood per frame of each tying)."""
    expanded = with_contexts(hmm, context_keys(seqs))
    chains = [expanded.rows(q) for q in seqs]
    held = [i for i in range(len(XX)) if i % HELD_OUT == HELD_OUT - 1]
    rest = [i for i in range(len(XX)) if i % HELD_OUT != HELD_OUT - 1]
    if not held or not rest:
        return hmm, "context models: too few takes to choose a tying (kept phone states only)", {}
    acc_rest = accumulate(expanded, XX, chains, rest, pool=pool)
    acc_held = accumulate(expanded, XX, chains, held, pool=pool)
    score = {}
    for name, kinds in TYINGS.items():
        m = tie(expanded, acc_rest, kinds, var_floor=var_floor, min_occupancy=min_occupancy)
        rows = {i: m.rows(seqs[i]) for i in held}
        a = accumulate(m, XX, [rows.get(i) for i in range(len(XX))], held, pool=pool)
        score[name] = a.log_p / max(a.frames, 1)
    best = max(score, key=lambda k: score[k])
    final = tie(expanded, acc_rest.merged(acc_held), TYINGS[best], var_floor=var_floor, min_occupancy=min_occupancy)
    told = ", ".join(f"{k} {v:.3f}" for k, v in score.items())
    return final, (f"context models: {best} ({len(final.contexts)} context states; held-out log-likelihood per "
                   f"frame {told})"), score


def hard_accumulators(hmm_shape: tuple[int, int], X, seqs, labels) -> Accumulators:
    """Single-Gaussian statistics of hard state labels (−1 = unlabelled frame)."""
    G, D = hmm_shape
    acc = Accumulators.zeros(G, 1, D)
    for x, seq, lab in zip(X, seqs, labels):
        ok = lab >= 0
        lab_ok = lab[ok]
        g = seq[lab_ok // 3] * 3 + lab_ok % 3
        np.add.at(acc.occ[:, 0], g, 1.0)
        np.add.at(acc.first[:, 0], g, x[ok])
        np.add.at(acc.second[:, 0], g, x[ok] ** 2)
        same = np.r_[lab_ok[1:] == lab_ok[:-1], False]
        np.add.at(acc.loops, g[same], 1.0)
        np.add.at(acc.steps, g[~same], 1.0)
        acc.frames += int(ok.sum())
    return acc


def uniform_labels(T: int, n_phones: int) -> np.ndarray:
    """State labels 0 … 3n−1 cutting T frames into equal segments (the flat start)."""
    return np.minimum((np.arange(T) * 3 * n_phones) // max(T, 1), 3 * n_phones - 1).astype(np.int64)


def flat_labels(T: int, seq: list[str], speech: tuple[int, int] | None) -> np.ndarray:
    """The uniform segmentation of ``seq`` (silence, phones…, silence) over T frames; when the
    speech span is known the edge silences get the frames outside it and the phones share the
    rest equally."""
    n = len(seq)
    if speech is None or n < 3 or seq[0] != "sil" or seq[-1] != "sil":
        return uniform_labels(T, n)
    a, b = max(3, speech[0]), min(T - 3, speech[1])
    if b - a < 3 * (n - 2):
        return uniform_labels(T, n)
    lab = np.empty(T, np.int64)
    lab[:a] = uniform_labels(a, 1)
    lab[a:b] = 3 + uniform_labels(b - a, n - 2)
    lab[b:] = 3 * (n - 1) + uniform_labels(T - b, 1)
    return lab


def initial_models(phones: list[str], X, seqs, utts: list[Utterance], *, var_floor: float) -> PhoneHMM:
    """Single-Gaussian models from the uniform segmentation; the states that seeded takes cover
    (≥ 3 frames) from those takes' seed spans alone, and the states that labelled takes cover from
    their labels alone (labels before seeds)."""
    pidx = {p: i for i, p in enumerate(phones)}
    G, D = 3 * len(phones), X[0].shape[1]
    iseqs = [np.array([pidx[p] for p in s]) for s in seqs]
    spans = [u.labelled if u.labelled is not None else u.seed for u in utts]
    lab = [flat_labels(len(x), s, u.speech) if sp is None else flat_states([(a, b) for _, a, b in sp], len(x))
           for x, s, u, sp in zip(X, seqs, utts, spans)]
    acc = hard_accumulators((G, D), X, iseqs, lab)
    for tier in ([u.seed is not None and u.labelled is None for u in utts], [u.labelled is not None for u in utts]):
        if any(tier):                      # seeds, then labels (the truth), take over the states they cover
            fix = hard_accumulators((G, D), [x for x, f in zip(X, tier) if f], [s for s, f in zip(iseqs, tier) if f],
                                    [a for a, f in zip(lab, tier) if f])
            acc = _prefer(fix, acc, fix.occ[:, 0] >= 3)
    n = np.maximum(acc.occ, 1e-12)[..., None]
    mu = acc.first / n
    var = np.maximum(acc.second / n - mu * mu, var_floor)
    empty = acc.occ[:, 0] < 1
    mu[empty], var[empty] = 0.0, 1.0
    tot = acc.loops + acc.steps
    p_stay = np.clip(np.where(tot > 0, acc.loops / np.maximum(tot, 1e-12), 0.6), 0.05, 0.95).reshape(-1, 3)
    big, init = bigram(iseqs, len(phones))
    return PhoneHMM(list(phones), np.ones((G, 1)), mu, var, np.log(p_stay), np.log1p(-p_stay), big, init,
                    np.zeros(D), np.ones(D))


def _prefer(a: Accumulators, b: Accumulators, rows: np.ndarray) -> Accumulators:
    """``a``'s statistics for the states ``rows`` (bool [G]), ``b``'s for the rest."""
    return Accumulators(np.where(rows[:, None], a.occ, b.occ), np.where(rows[:, None, None], a.first, b.first),
                        np.where(rows[:, None, None], a.second, b.second), np.where(rows, a.loops, b.loops),
                        np.where(rows, a.steps, b.steps))


def realign(hmm: PhoneHMM, xx: np.ndarray, utt: Utterance, optional_silence: float) -> list[str] | None:
    """The phone sequence (pauses and pronunciations chosen) of the best path through the
    utterance's transcript graph (``xx``: [x², x] of its standardised features); None when the
    frames are too few for it."""
    tg = text_graph(hmm, utt.prons, optional_silence)
    try:
        a = viterbi_graph(tg.emissions(hmm, xx), tg.graph)
    except ValueError:
        return None
    return [tg.labels[int(n)] for n in a.nodes]


def train_flat_start(utts: list[Utterance], *, cfg: SelfLabelConfig = SelfLabelConfig(),
                     say: Callable[[str], None] | None = None) -> PhoneHMM:
    """Phone HMMs trained from ``utts``' transcripts (and labels, where given) by the steps of
    ``cfg.schedule``; ``say`` hears one line per step (round, mean log-likelihood per frame)."""
    say = say or (lambda _m: None)
    phones = sorted({p for u in utts for alts in u.prons for pron in alts for p in pron}
                    | {p for u in utts for spans in (u.labelled, u.seed) if spans for p, _, _ in spans} | {"sil"})
    allx = np.vstack([u.feats for u in utts])
    mean, std = allx.mean(0), allx.std(0) + 1e-6
    X = [((u.feats - mean) / std).astype(np.float32) for u in utts]
    XX = [squares(x) for x in X]
    seqs = [u.first_sequence() for u in utts]
    hmm = initial_models(phones, X, seqs, utts, var_floor=cfg.var_floor)
    n_lab = sum(u.labelled is not None for u in utts)
    n_seed = sum(u.labelled is None and u.seed is not None for u in utts)
    how = [f"{n_lab} labelled takes seed the models"] if n_lab else []
    how += [f"{n_seed} takes segmented by the generic front end"] if n_seed else []
    say(f"aligner: flat start on {len(utts)} takes ({len(allx)} frames, {len(phones)} phones; "
        + ("; ".join(how) if how else "uniform segmentation") + ")")
    with ThreadPoolExecutor(THREADS) as pool:
        hmm, acc, tying = _run_schedule(hmm, XX, seqs, utts, cfg, say, pool)
    pidx = {p: i for i, p in enumerate(phones)}
    hmm.bigram, hmm.initial = bigram([[pidx[p] for p in s] for s in seqs], len(phones))
    hmm.feat_mean, hmm.feat_std = mean, std
    hmm.config = {"schedule": list(cfg.schedule), "optional_silence": cfg.optional_silence}
    hmm.summary = {"utterances": len(utts), "frames": int(len(allx)), "phones": len(phones),
                   "labelled": n_lab, "seeded": n_seed, "log_likelihood_per_frame": round(acc.log_p / max(acc.frames, 1), 4)
                   if acc is not None else None, "contexts": tying, "context_states": len(hmm.contexts)}
    return hmm


def _run_schedule(hmm: PhoneHMM, XX, seqs: list[list[str]], utts: list[Utterance], cfg: SelfLabelConfig, say, pool):
    """The steps of ``cfg.schedule`` (``seqs`` updated in place by realignment): (model, last E step's
    statistics, the context tying chosen or None)."""
    acc, tying = None, None
    total = len(cfg.schedule)
    for k, step in enumerate(cfg.schedule, 1):
        if step == "em":
            acc = em_pass(hmm, XX, seqs, pool=pool)
            hmm = m_step(hmm, acc, var_floor=cfg.var_floor, min_occupancy=cfg.min_occupancy)
            m = int((hmm.weights > 0).sum(1).max())
            say(f"aligner round {k}/{total}: embedded re-estimation, ≤{m} Gaussians/state, "
                f"log-likelihood {acc.log_p / max(acc.frames, 1):.3f} per frame"
                + (f" ({acc.skipped} takes too short for their text)" if acc.skipped else ""))
        elif step == "realign":
            todo = [i for i, u in enumerate(utts) if u.labelled is None]
            found = pool.map(realign, [hmm] * len(todo), [XX[i] for i in todo], [utts[i] for i in todo],
                             [cfg.optional_silence] * len(todo))
            for i, seq in zip(todo, found):
                if seq is not None:
                    seqs[i] = seq
            pauses = sum(max(0, sum(q == "sil" for q in seqs[i][1:-1])) for i in todo)
            say(f"aligner round {k}/{total}: Viterbi realignment, {pauses} pauses between words")
        elif step.startswith("split"):
            if acc is None:
                acc = em_pass(hmm, XX, seqs, pool=pool)
            hmm = split_mixtures(hmm, int(step[5:]), acc.occ, min_occupancy=cfg.min_occupancy)
            say(f"aligner round {k}/{total}: mixtures split to ≤{int(step[5:])} Gaussians/state")
        elif step == "context":
            hmm, line, scores = choose_contexts(hmm, XX, seqs, var_floor=cfg.var_floor,
                                                min_occupancy=cfg.min_occupancy, pool=pool)
            tying = max(scores, key=lambda t: scores[t]) if scores else None
            say(f"aligner round {k}/{total}: {line}")
        else:
            raise ValueError(f"unknown schedule step {step!r}")
    return hmm, acc, tying

