"""Speaker-dependent phone HMMs: 3 emitting states per phone, diagonal-GMM emissions, a phone
bigram, and training by Viterbi re-estimation from the corpus's own labels.

Features are MFCC c1…c16 (cepstral-mean subtracted) + Δ + ΔΔ, 10 ms frames, standardised.
"""

from __future__ import annotations

import io
import json
import warnings
from dataclasses import dataclass, field

import numpy as np

from avdb.align.decode import NEG_INF, Graph, viterbi_graph
from avdb.config import AlignerConfig
from avdb.corpus.phones import phone_class


def features(mfcc: np.ndarray) -> np.ndarray:
    """[T, 16] CMS MFCC → [T, 48] with Δ and ΔΔ (librosa, 9-frame window, edges repeated)."""
    import librosa

    m = np.asarray(mfcc, dtype=np.float32).T
    if m.shape[1] < 3:
        m = np.repeat(m, 3, axis=1)[:, : max(3, m.shape[1])]
    width = min(9, m.shape[1] if m.shape[1] % 2 else m.shape[1] - 1)
    d1 = librosa.feature.delta(m, width=max(3, width), order=1, mode="nearest")
    d2 = librosa.feature.delta(m, width=max(3, width), order=2, mode="nearest")
    return np.vstack([m, d1, d2]).T[: len(mfcc)]


def squares(x: np.ndarray) -> np.ndarray:
    """[x², x] [T, 2D] (float32): what :class:`GaussianTable` scores."""
    x = np.asarray(x, np.float32)
    return np.hstack([x * x, x])


def logsumexp_components(ll: np.ndarray) -> np.ndarray:
    """log Σ_m exp(ll[..., m]) over the last axis (the mixture's log-likelihood), compiled."""
    from avdb.align.kernels import mixture_logsumexp

    return mixture_logsumexp(ll)


@dataclass(frozen=True)
class GaussianTable:
    """The diagonal Gaussians of G states × M components as ``[x², x] @ A + b`` (float32):
    ``A = [−½ σ⁻²; μ σ⁻²]`` [2D, G · M], ``b = −½ (Σ μ² σ⁻² + Σ log 2πσ²) + log w`` [G · M]."""

    A: np.ndarray
    b: np.ndarray
    M: int

    @classmethod
    def of(cls, weights: np.ndarray, means: np.ndarray, variances: np.ndarray) -> GaussianTable:
        G, M, D = means.shape
        inv = 1.0 / variances
        A = np.concatenate([-0.5 * inv, means * inv], axis=2).reshape(G * M, 2 * D).T
        b = -0.5 * ((means ** 2 * inv).sum(-1) + np.log(2 * np.pi * variances).sum(-1)) \
            + np.log(np.maximum(weights, 1e-12))
        return cls(np.ascontiguousarray(A, dtype=np.float32), b.reshape(-1).astype(np.float32), M)

    def scores(self, xx: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Log ``w N(x)`` [T, len(states), M] of the components of ``states`` (global indices) for
        ``xx`` = :func:`squares` of standardised features."""
        cols = (np.asarray(states)[:, None] * self.M + np.arange(self.M)[None, :]).reshape(-1)
        return (xx @ self.A[:, cols] + self.b[cols]).reshape(len(xx), len(states), self.M)


ENTRY, EXIT = 0, 2     # the states a phone's neighbours may shape (its first and last)


def context_of(phone: str) -> str:
    """What a neighbour contributes to a context-dependent state: its phone class
    (:data:`avdb.corpus.phones.PHONE_CLASSES`; an utterance's edge counts as silence)."""
    return phone_class(phone)


@dataclass
class PhoneHMM:
    """3-state phone HMMs. Rows 0 … 3P − 1 of the emission arrays are the phones' own states
    (phone · 3 + k); ``contexts`` adds context-dependent rows after them: (phone, k, class) → row,
    k = ENTRY (shaped by the previous phone's class) or EXIT (by the next one's). A state whose
    context has no row of its own uses the phone's row. Transitions stay per phone."""

    phones: list[str]
    weights: np.ndarray      # [G, M] (G = 3 · phones + context rows)
    means: np.ndarray        # [G, M, D]
    variances: np.ndarray    # [G, M, D]
    loop: np.ndarray         # [P, 3] log self-loop probabilities
    step: np.ndarray         # [P, 3] log forward probabilities
    bigram: np.ndarray       # [P, P] log P(next | previous)
    initial: np.ndarray      # [P] log P(first phone)
    feat_mean: np.ndarray    # [D]
    feat_std: np.ndarray     # [D]
    config: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    contexts: dict = field(default_factory=dict)     # (phone, ENTRY | EXIT, class) → row ≥ 3P
    _table: GaussianTable | None = field(default=None, init=False, repr=False, compare=False)
    _index: dict | None = field(default=None, init=False, repr=False, compare=False)
    _parent: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def index(self, phone: str) -> int:
        if self._index is None:
            self._index = {p: i for i, p in enumerate(self.phones)}
        return self._index[phone] if phone in self._index else self.phones.index(phone)

    def parent(self) -> np.ndarray:
        """[G] the phone state (phone · 3 + k) every row belongs to."""
        if self._parent is None:
            out = np.arange(len(self.weights))
            for (p, k, _), row in self.contexts.items():
                out[row] = self.index(p) * 3 + k
            self._parent = out
        return self._parent

    def node_rows(self, model: str, left: str | None, right: str | None) -> tuple[int, int, int]:
        """Rows of the 3 states of ``model`` between a phone of context ``left`` and one of ``right``."""
        b = self.index(model) * 3
        return (self.contexts.get((model, ENTRY, left), b), b + 1, self.contexts.get((model, EXIT, right), b + 2))

    def rows(self, seq: list[str]) -> np.ndarray:
        """Rows [3 · len(seq)] of the states of a phone sequence (its edges count as silence)."""
        if not self.contexts:
            p = np.array([self.index(q) for q in seq])
            return (p[:, None] * 3 + np.arange(3)[None, :]).reshape(-1)
        ctx = [context_of(q) for q in seq]
        edge = context_of("sil")
        return np.array([r for i, q in enumerate(seq) for r in
                         self.node_rows(q, ctx[i - 1] if i else edge, ctx[i + 1] if i + 1 < len(seq) else edge)])

    def gaussians(self) -> GaussianTable:
        """Every Gaussian's log-density as one linear map of [x², x] (computed once per model)."""
        if self._table is None:
            self._table = GaussianTable.of(self.weights, self.means, self.variances)
        return self._table

    def component_scores(self, feats: np.ndarray, phones: list[int] | None = None, *,
                         standardised: bool = False) -> np.ndarray:
        """Log ``w_m N(x_t; μ_m, σ²_m)`` of every mixture component of every state of every phone
        (or of ``phones`` only): [T, 3 · n_phones, M]. ``standardised``: ``feats`` are already
        (x − feat_mean) / feat_std."""
        x = (feats if standardised else (feats - self.feat_mean) / self.feat_std).astype(np.float32)
        sel = np.arange(len(self.phones)) if phones is None else np.asarray(phones)
        states = (sel[:, None] * 3 + np.arange(3)[None, :]).reshape(-1)
        return self.gaussians().scores(squares(x), states)

    def emissions(self, feats: np.ndarray, phones: list[int] | None = None, *,
                  standardised: bool = False) -> np.ndarray:
        """Log emission scores [T, P, 3] of every state (or of ``phones`` only: [T, len(phones), 3])."""
        out = logsumexp_components(self.component_scores(feats, phones, standardised=standardised))
        n = len(self.phones) if phones is None else len(phones)
        return out.reshape(len(feats), n, 3).astype(np.float64)

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez_compressed(buf, weights=self.weights, means=self.means, variances=self.variances, loop=self.loop,
                            step=self.step, bigram=self.bigram, initial=self.initial, feat_mean=self.feat_mean,
                            feat_std=self.feat_std,
                            meta=np.frombuffer(json.dumps({"phones": self.phones, "config": self.config,
                                                           "summary": self.summary,
                                                           "contexts": [[*k, r] for k, r in self.contexts.items()]
                                                           }).encode(), dtype=np.uint8))
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> PhoneHMM:
        z = np.load(io.BytesIO(data))
        meta = json.loads(bytes(z["meta"]).decode())
        return cls(meta["phones"], z["weights"], z["means"], z["variances"], z["loop"], z["step"], z["bigram"],
                   z["initial"], z["feat_mean"], z["feat_std"], meta["config"], meta["summary"],
                   {(p, int(k), c): int(r) for p, k, c, r in meta.get("contexts", [])})


def linear_graph(hmm: PhoneHMM, phone_idx: list[int]) -> tuple[Graph, list[int]]:
    n = len(phone_idx)
    arcs = np.full((n, n), NEG_INF)
    arcs[np.arange(n - 1), np.arange(1, n)] = 0.0
    start = np.full(n, NEG_INF)
    start[0] = 0.0
    final = np.full(n, NEG_INF)
    final[-1] = 0.0
    return Graph(arcs, start, final, hmm.loop[phone_idx], hmm.step[phone_idx]), phone_idx


def node_emissions(emit: np.ndarray, phone_idx: list[int]) -> np.ndarray:
    return emit[:, phone_idx, :]


def flat_states(spans: list[tuple[int, int]], T: int) -> np.ndarray:
    """State labels (phone position · 3 + k) from phone frame spans split in equal thirds."""
    lab = np.full(T, -1, dtype=np.int64)
    for i, (a, b) in enumerate(spans):
        b = max(b, a + 1)
        cuts = np.linspace(a, b, 4).round().astype(int)
        for k in range(3):
            lab[cuts[k]:max(cuts[k + 1], cuts[k] + 1)] = i * 3 + k
    return lab


def train_hmm(utts: list[tuple[np.ndarray, list[str], list[tuple[int, int]]]], *,
              cfg: AlignerConfig = AlignerConfig(), progress=None) -> PhoneHMM:
    """Train from (features [T, 48], phones, frame spans) of every training utterance.

    ``progress(stage, done, total)`` hears each round's state fits (``avdb.progress``)."""
    import sklearn.mixture  # noqa: F401  (loaded before the thread limit, which only reaches loaded libraries)

    from avdb.align.kernels import one_thread

    with one_thread():
        return _train_hmm(utts, cfg, progress)


def _train_hmm(utts, cfg: AlignerConfig, progress) -> PhoneHMM:
    from sklearn.mixture import GaussianMixture

    phones = sorted({p for _, ps, _ in utts for p in ps})
    pidx = {p: i for i, p in enumerate(phones)}
    allx = np.vstack([x for x, _, _ in utts])
    mean, std = allx.mean(0), allx.std(0) + 1e-6
    X = [(x - mean) / std for x, _, _ in utts]
    seqs = [[pidx[p] for p in ps] for _, ps, _ in utts]
    labels = [flat_states(sp, len(x)) for x, (_, _, sp) in zip(X, utts)]
    P, D, M = len(phones), allx.shape[1], cfg.components
    hmm = None
    for rnd in range(cfg.rounds + 1):
        frames: list[list[np.ndarray]] = [[] for _ in range(3 * P)]
        durations = np.zeros((P, 3))
        counts = np.zeros((P, 3))
        for x, seq, lab in zip(X, seqs, labels):
            ok = lab >= 0
            glob = np.array(seq)[lab[ok] // 3] * 3 + lab[ok] % 3
            for s in np.unique(glob):
                frames[s].append(x[ok][glob == s])
            runs = np.r_[0, np.flatnonzero(np.diff(lab) != 0) + 1]
            for a, b in zip(runs, np.r_[runs[1:], len(lab)]):
                if lab[a] >= 0:
                    p, k = seq[lab[a] // 3], lab[a] % 3
                    durations[p, k] += b - a
                    counts[p, k] += 1
        W = np.full((3 * P, M), 1.0 / M)
        MU = np.zeros((3 * P, M, D))
        VAR = np.ones((3 * P, M, D))
        for s in range(3 * P):
            if progress and s % 8 == 0:
                progress(f"aligner round {rnd + 1} of {cfg.rounds + 1}: fitting states", s, 3 * P)
            data = np.vstack(frames[s]) if frames[s] else np.zeros((0, D))
            if len(data) < 2:
                continue
            k = int(min(M, max(1, len(data) // 10)))
            with warnings.catch_warnings():     # a state that converges slowly is still usable
                warnings.simplefilter("ignore")
                g = GaussianMixture(n_components=k, covariance_type="diag", reg_covar=1e-3, max_iter=60,
                                    random_state=0).fit(data)
            W[s, :k], W[s, k:] = g.weights_, 0.0
            MU[s, :k], MU[s, k:] = g.means_, g.means_[0]
            VAR[s, :k], VAR[s, k:] = g.covariances_, 1.0
        mean_dur = np.where(counts > 0, durations / np.maximum(counts, 1), 3.0)
        p_stay = np.clip(1.0 - 1.0 / np.maximum(mean_dur, 1.0), 0.05, 0.95)
        hmm = PhoneHMM(phones, W, MU, VAR, np.log(p_stay), np.log(1 - p_stay), *bigram(seqs, P),
                       np.zeros(D), np.ones(D))
        if rnd < cfg.rounds:
            new_labels = []
            for x, seq, prev in zip(X, seqs, labels):
                g, _ = linear_graph(hmm, seq)
                try:
                    a = viterbi_graph(node_emissions(hmm.emissions(x), seq), g)
                    new_labels.append(np.repeat(np.arange(len(a.nodes)), a.end - a.start) * 3 + a.states)
                except ValueError:      # too few frames for the phones: keep the previous labels
                    new_labels.append(prev)
            labels = new_labels
    assert hmm is not None                  # range(cfg.rounds + 1) ran at least once
    hmm.feat_mean, hmm.feat_std = mean, std
    hmm.config = {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}
    hmm.summary = {"utterances": len(utts), "frames": int(len(allx)), "phones": P}
    return hmm


def bigram(seqs: list[list[int]] | list[np.ndarray], P: int) -> tuple[np.ndarray, np.ndarray]:
    """Add-one smoothed log bigram P(next | prev) [P, P] and log initial [P]."""
    C = np.ones((P, P))
    first = np.ones(P)
    for s in seqs:
        first[s[0]] += 1
        for a, b in zip(s[:-1], s[1:]):
            C[a, b] += 1
    return np.log(C / C.sum(1, keepdims=True)), np.log(first / first.sum())
