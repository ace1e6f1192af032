"""The ``phone_window`` guide at the cost of a few frames (DESIGN §14).

A stream asks the guide (lever ``guide_window``: :class:`avdb.select.trajectory.WindowGuide`) for a
handful of frames about 45 times a second, and for the knots of a window of targets at every search.
:func:`avdb.select.phone_window.predict_phone_window` builds each frame's window one offset at a time
(15 passes of searchsorted, clip and where), which for 8 frames costs far more than the arithmetic.
:func:`predict_window` computes the same numbers — the same window codes, the same sums in the same
order — with every offset at once, and :class:`LiveWindowGuide` is the guide that uses it (its
predictions equal :class:`WindowGuide`'s: tested). :func:`live_guide` gives a live model's selector
this guide.
"""

from __future__ import annotations

import numpy as np

from avdb.select.phone_window import EDGE, PhoneWindow
from avdb.select.trajectory import WindowGuide


def window_columns(pcode: np.ndarray, ccode: np.ndarray, start_s: np.ndarray, end_s: np.ndarray, times: np.ndarray,
                   *, edge_phone: int, edge_class: int, context: int, fps: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`avdb.select.phone_window.window_codes` for segments given as model codes (``pcode``,
    ``ccode`` [S]): (phone column [n, 2·context+1], class column [n, 2·context+1]) of every window
    step of every frame, before the one-hot block offsets."""
    n, S = len(times), len(start_s)
    steps = 2 * context + 1
    offsets = np.array([k / fps for k in range(-context, context + 1)])
    t = times[:, None] + offsets[None, :]                                # [n, steps], as times + k / fps
    if S:
        j = np.searchsorted(start_s, t, side="right") - 1
        np.clip(j, 0, S - 1, out=j)
        inside = (t >= start_s[j]) & (t < end_s[j])
        p = np.where(inside, pcode[j], edge_phone)
        c = np.where(inside, ccode[j], edge_class)
    else:
        p = np.full((n, steps), edge_phone, dtype=np.int64)
        c = np.full((n, steps), edge_class, dtype=np.int64)
    return p, c


def predict_window(model: PhoneWindow, pcode: np.ndarray, ccode: np.ndarray, start_s: np.ndarray, end_s: np.ndarray,
                   times: np.ndarray) -> np.ndarray:
    """:func:`avdb.select.phone_window.predict_phone_window` [n, 15] for segments as model codes."""
    start_s, end_s, times = (np.asarray(a, dtype=np.float64) for a in (start_s, end_s, times))
    P = len(model.phones)
    block = P + len(model.classes)
    p, c = window_columns(pcode, ccode, start_s, end_s, times, edge_phone=model.phones[EDGE],
                          edge_class=model.classes[EDGE], context=model.context, fps=model.fps)
    steps = p.shape[1]
    base = np.arange(steps) * block
    cols = np.empty((len(times), 2 * steps), dtype=np.int64)             # [p0, c0, p1, c1, …] as window_codes
    cols[:, 0::2] = base + p
    cols[:, 1::2] = base + P + c
    S = len(start_s)
    if S:
        j = np.searchsorted(start_s, times, side="right") - 1
        np.clip(j, 0, S - 1, out=j)
        pos = np.clip((times - start_s[j]) / np.maximum(end_s[j] - start_s[j], 1e-9), 0.0, 1.0)
    else:
        pos = np.zeros(len(times))
    posf = np.column_stack([pos, pos ** 2, np.sin(np.pi * pos)])
    if model.kind == "ridge":
        assert model.weights is not None
        Z = _gathered_sum(cols, posf, model.weights[:-1]) + model.weights[-1]
    else:
        assert model.layers is not None
        w1, b1, w2, b2 = model.layers
        Z = np.maximum(_gathered_sum(cols, posf, w1) + b1, 0.0) @ w2 + b2
    out = Z * model.y_std + model.y_mean
    out[:, model.missing] = np.nan
    return out


def _gathered_sum(cols: np.ndarray, posf: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``posf @ W[base:] + W[cols[:, 0]] + W[cols[:, 1]] + …``, summed in that order (as
    :func:`avdb.select.phone_window._design_times`)."""
    base = W.shape[0] - posf.shape[1]
    first = posf.astype(np.float32).astype(np.float64) @ W[base:]
    # numpy reduces an axis that is not the innermost one term by term, first to last
    return np.concatenate([first[:, None, :], W[cols]], axis=1).sum(axis=1)


class LiveWindowGuide(WindowGuide):
    """:class:`WindowGuide` predicting through :func:`predict_window` (the same values)."""

    _codes: tuple[int, np.ndarray, np.ndarray] | None = None

    @classmethod
    def of(cls, guide: WindowGuide) -> LiveWindowGuide:
        return cls(guide.vis, guide.scale, guide.model, guide.vocab)

    def _model_codes(self, phone: np.ndarray, cls_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Model columns of selector codes (the selector's vocabulary grows with new inputs)."""
        m = self.model
        if self._codes is None or self._codes[0] != len(self.vocab):
            names = list(self.vocab)                         # code i is the i-th name inserted
            ep, ec = m.phones[EDGE], m.classes[EDGE]
            self._codes = (len(self.vocab), np.array([m.phones.get(str(n), ep) for n in names], dtype=np.int64),
                           np.array([m.classes.get(str(n), ec) for n in names], dtype=np.int64))
        return self._codes[1][phone], self._codes[2][cls_]

    def targets(self, b) -> tuple[np.ndarray, np.ndarray]:
        cached = self._cache.get(id(b))
        if cached is not None and cached[0] is b:
            return cached[1], cached[2]
        start, end = b.start_s, b.end_s
        assert start is not None and end is not None
        kt = (start[:, None] + (end - start)[:, None] * np.array([0.25, 0.5, 0.75])[None, :]).reshape(-1)
        pred = predict_window(self.model, *self._model_codes(b.phone, b.cls), start, end, kt)
        target = np.nan_to_num(pred).reshape(len(start), -1).astype(np.float32)
        known = np.ones(len(start), dtype=np.bool_)
        self._cache.clear()
        self._cache[id(b)] = (b, target, known)
        return target, known

    def trajectory(self, b, start_s: np.ndarray, end_s: np.ndarray, times: np.ndarray) -> np.ndarray:
        return np.nan_to_num(predict_window(self.model, *self._model_codes(b.phone, b.cls), start_s, end_s, times))


def live_guide(sel) -> None:
    """Give selector ``sel`` (a live model's own) the :class:`LiveWindowGuide` of its window guide
    (nothing when its guide is the 3-knot means)."""
    g = sel.guide
    if isinstance(g, WindowGuide) and not isinstance(g, LiveWindowGuide):
        sel._guide = LiveWindowGuide.of(g)
