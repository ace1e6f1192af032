"""The sliding-window phone regressor of Taylor et al. 2017 ("A deep learning approach for
generalized speech animation"), used as the ``phone_window`` baseline and as a guide trajectory.

Input of output frame t: the one-hot phone and phone class at t + k/fps for k = −c…c (c = 7:
±93 ms at 75 fps; "edge" outside the utterance), plus the position within the centre phone
(0 at its start, 1 at its end). Output: the 15 FAPs (FAPU) of frame t.
Model: ridge regression (closed form, sparse design) or a small MLP (scikit-learn).
Pure functions on arrays; segments and times share one time axis (s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EDGE = "<edge>"
POSITION_FEATURES = 3      # position p in the centre phone: p, p², sin(πp)


@dataclass(frozen=True)
class PhoneWindow:
    """A fitted phone-window regressor."""

    phones: dict[str, int]       # phone → one-hot column
    classes: dict[str, int]
    context: int                 # ± frames
    fps: float                   # frames per second of the window steps
    kind: str                    # "ridge" | "mlp"
    weights: np.ndarray | None   # [d + 1, 15] ridge weights (last row: intercept)
    layers: tuple | None         # MLP (W1 [d, h], b1 [h], W2 [h, 15], b2 [15]) on standardised FAPs
    y_mean: np.ndarray           # [15]
    y_std: np.ndarray            # [15]
    missing: np.ndarray          # [15] bool: FAPs never captured in training (predicted NaN)

    @property
    def width(self) -> int:
        return (2 * self.context + 1) * (len(self.phones) + len(self.classes)) + POSITION_FEATURES


def window_codes(phone: np.ndarray, phone_class: np.ndarray, start_s: np.ndarray, end_s: np.ndarray,
                 times: np.ndarray, *, phones: dict[str, int], classes: dict[str, int], context: int = 7,
                 fps: float = 75.0) -> tuple[np.ndarray, np.ndarray]:
    """The window of every output frame as (one-hot columns [n, 2·(2·context+1)], position
    features [n, 3]): each frame's row of the design matrix has a 1 in every listed column.

    phone, phone_class : [S] labels of segments sorted by start (several utterances may share the
    axis if they are separated by gaps); start_s, end_s : [S] s; times : [n] output frame times (s).
    A window step outside every segment reads as the edge symbol; unknown labels map to the edge."""
    phone, phone_class = np.asarray(phone).astype(str), np.asarray(phone_class).astype(str)
    start_s, end_s, times = (np.asarray(a, dtype=np.float64) for a in (start_s, end_s, times))
    n, S = len(times), len(start_s)
    P, C = len(phones), len(classes)
    pcode = np.array([phones.get(p, phones[EDGE]) for p in phone], dtype=np.int64)
    ccode = np.array([classes.get(c, classes[EDGE]) for c in phone_class], dtype=np.int64)
    cols = []
    block = P + C
    for i, k in enumerate(range(-context, context + 1)):
        t = times + k / fps
        j = np.clip(np.searchsorted(start_s, t, side="right") - 1, 0, max(S - 1, 0))
        inside = (t >= start_s[j]) & (t < end_s[j]) if S else np.zeros(n, bool)
        cols += [i * block + np.where(inside, pcode[j], phones[EDGE]),
                 i * block + P + np.where(inside, ccode[j], classes[EDGE])]
    j = np.clip(np.searchsorted(start_s, times, side="right") - 1, 0, max(S - 1, 0))
    pos = np.clip((times - start_s[j]) / np.maximum(end_s[j] - start_s[j], 1e-9), 0.0, 1.0) if S else np.zeros(n)
    return np.stack(cols, axis=1), np.column_stack([pos, pos ** 2, np.sin(np.pi * pos)])


def window_design(phone: np.ndarray, phone_class: np.ndarray, start_s: np.ndarray, end_s: np.ndarray,
                  times: np.ndarray, *, phones: dict[str, int], classes: dict[str, int], context: int = 7,
                  fps: float = 75.0):
    """Sparse design matrix [len(times), width] (scipy CSR, float32) of :func:`window_codes`
    (for fitting; prediction gathers the same columns without scipy)."""
    from scipy import sparse

    cols, posf = window_codes(phone, phone_class, start_s, end_s, times, phones=phones, classes=classes,
                              context=context, fps=fps)
    n, k = cols.shape
    base = (2 * context + 1) * (len(phones) + len(classes))
    rows = np.concatenate([np.repeat(np.arange(n), k), np.tile(np.arange(n), POSITION_FEATURES)])
    columns = np.concatenate([cols.reshape(-1), np.repeat(base + np.arange(POSITION_FEATURES), n)])
    data = np.concatenate([np.ones(n * k, np.float32), posf.T.reshape(-1).astype(np.float32)])
    return sparse.csr_matrix((data, (rows, columns)), shape=(n, base + POSITION_FEATURES), dtype=np.float32)


def _design_times(cols: np.ndarray, posf: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``X @ W`` for the design rows given by ``cols``/``posf`` ([width, m] W), in numpy."""
    base = W.shape[0] - POSITION_FEATURES
    out = posf.astype(np.float32).astype(np.float64) @ W[base:]
    for i in range(cols.shape[1]):      # one gather per window column: no [n, k, m] temporary
        out += W[cols[:, i]]
    return out


def fit_phone_window(phone, phone_class, start_s, end_s, times, faps: np.ndarray, *, context: int = 7,
                     fps: float = 75.0, kind: str = "ridge", lam: float = 1.0, hidden: int = 64,
                     max_iter: int = 80, seed: int = 0) -> PhoneWindow:
    """Fit on training frames. faps : [n, 15] recorded FAPs at ``times`` (NaN = not captured).

    Ridge: W = (XᵀX + λI)⁻¹ XᵀY (intercept unpenalised). MLP: one hidden layer of ``hidden``
    ReLU units (adam, at most ``max_iter`` epochs, early stopping on 10 % of the training frames,
    fixed seed) on standardised FAPs."""
    if kind not in ("ridge", "mlp"):
        raise ValueError(f"kind={kind!r} must be 'ridge' or 'mlp'")
    phone_s, class_s = np.asarray(phone).astype(str), np.asarray(phone_class).astype(str)
    phones = {p: i for i, p in enumerate(sorted(set(phone_s.tolist()) | {EDGE}))}
    classes = {c: i for i, c in enumerate(sorted(set(class_s.tolist()) | {EDGE}))}
    X = window_design(phone_s, class_s, start_s, end_s, times, phones=phones, classes=classes,
                      context=context, fps=fps)
    faps = np.asarray(faps, dtype=np.float64)
    missing = ~np.isfinite(faps).any(axis=0)
    Y = np.where(np.isfinite(faps), faps, np.nan)
    import warnings

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # FAPs captured in < 2 frames
        y_mean = np.where(missing, 0.0, np.nanmean(np.where(missing[None, :], 0.0, Y), axis=0))
        y_std = np.where(missing, 1.0, np.nanstd(np.where(missing[None, :], 0.0, Y), axis=0))
    y_std = np.where(y_std > 1e-9, y_std, 1.0)
    Z = np.nan_to_num((Y - y_mean) / y_std)        # a missing value counts as the mean
    weights = layers = None
    if kind == "ridge":
        from scipy import sparse

        Xa = sparse.hstack([X, np.ones((X.shape[0], 1), np.float32)]).tocsr()
        A = (Xa.T @ Xa).toarray().astype(np.float64)
        reg = lam * np.eye(A.shape[0])
        reg[-1, -1] = 0.0
        weights = np.linalg.solve(A + reg, np.asarray(Xa.T @ Z))
    else:
        from sklearn.neural_network import MLPRegressor

        # early stopping on a held-back 10 % of the *training* frames (more epochs overfit)
        mlp = MLPRegressor(hidden_layer_sizes=(hidden,), max_iter=max_iter, random_state=seed,
                           early_stopping=len(Z) >= 200, n_iter_no_change=4, tol=1e-5, batch_size=256,
                           learning_rate_init=1e-3)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")        # ConvergenceWarning: max_iter is the budget
            mlp.fit(X, Z)
        (w1, w2), (b1, b2) = mlp.coefs_, mlp.intercepts_      # ReLU hidden layer, identity output
        layers = tuple(np.asarray(a, dtype=np.float64) for a in (w1, b1, w2, b2))
    return PhoneWindow(phones, classes, context, fps, kind, weights, layers, y_mean, y_std, missing)


def predict_phone_window(model: PhoneWindow, phone, phone_class, start_s, end_s, times) -> np.ndarray:
    """[len(times), 15] FAPs (FAPU) predicted on ``times`` for the given segments."""
    cols, posf = window_codes(phone, phone_class, start_s, end_s, times, phones=model.phones,
                              classes=model.classes, context=model.context, fps=model.fps)
    if model.kind == "ridge":
        assert model.weights is not None        # fit_phone_window gives a ridge model its weights
        Z = _design_times(cols, posf, model.weights[:-1]) + model.weights[-1]
    else:
        assert model.layers is not None         # … and an MLP its layers
        w1, b1, w2, b2 = model.layers
        Z = np.maximum(_design_times(cols, posf, w1) + b1, 0.0) @ w2 + b2
    out = Z * model.y_std + model.y_mean
    out[:, model.missing] = np.nan
    return out


def to_arrays(model: PhoneWindow) -> dict:
    """A JSON-able dict of the fitted model (for the store's statistics cache)."""
    arr = lambda a: None if a is None else np.asarray(a, dtype=np.float64).tolist()  # noqa: E731
    return {"phones": model.phones, "classes": model.classes, "context": model.context, "fps": model.fps,
            "kind": model.kind, "weights": arr(model.weights),
            "layers": None if model.layers is None else [arr(a) for a in model.layers],
            "y_mean": arr(model.y_mean), "y_std": arr(model.y_std), "missing": [bool(m) for m in model.missing]}


def from_arrays(d: dict) -> PhoneWindow:
    """The model :func:`to_arrays` wrote."""
    f = lambda a: None if a is None else np.asarray(a, dtype=np.float64)  # noqa: E731
    return PhoneWindow(dict(d["phones"]), dict(d["classes"]), int(d["context"]), float(d["fps"]), d["kind"],
                       f(d["weights"]), None if d["layers"] is None else tuple(f(a) for a in d["layers"]),
                       np.asarray(d["y_mean"], dtype=np.float64), np.asarray(d["y_std"], dtype=np.float64), np.asarray(d["missing"], dtype=bool))
