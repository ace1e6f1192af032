"""A minimal anti-aliased raster back end on numpy images (polygon fill and strokes).

The canvas is drawn at ``ss`` × the output size and box-filtered down, which anti-aliases the
edges. Work is confined to each shape's bounding box, so a frame of the face costs a few ms.
"""

from __future__ import annotations

import math

import numpy as np


def _u8(color) -> np.ndarray:
    return np.clip(np.round(np.asarray(color, float) * 255), 0, 255).astype(np.uint8)


def blank(width: int, height: int, background=(1.0, 1.0, 1.0), *, ss: int = 2) -> np.ndarray:
    """The supersampled empty image [height·ss, width·ss, 3] uint8 of one ``background`` colour:
    build it once and hand it to every :class:`Canvas` of a video (each frame copies it)."""
    return np.full((height * ss, width * ss, 3), _u8(background), np.uint8)


class Canvas:
    """An RGB image [h·ss, w·ss, 3] (uint8; colours given in 0…1); coordinates are output pixels.

    ``start``: the image to draw on (a copy of it is taken), e.g. one :func:`blank` made once for
    many frames; by default a fresh ``background``-coloured one."""

    def __init__(self, width: int, height: int, *, background=(1.0, 1.0, 1.0), ss: int = 2,
                 start: np.ndarray | None = None):
        self.w, self.h, self.ss = width, height, ss
        if start is None:
            start = blank(width, height, background, ss=ss)
        elif start.shape != (height * ss, width * ss, 3):
            raise ValueError(f"start.shape={start.shape} must be {(height * ss, width * ss, 3)}")
        self.img = start.copy()

    def _box(self, pts: np.ndarray, pad: float):
        return self._span(float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()),
                          float(pts[:, 1].max()), pad)

    def _span(self, xmin: float, xmax: float, ymin: float, ymax: float, pad: float):
        s = self.ss
        x0 = max(math.floor((xmin - pad) * s), 0)
        x1 = min(math.ceil((xmax + pad) * s) + 1, self.img.shape[1])
        y0 = max(math.floor((ymin - pad) * s), 0)
        y1 = min(math.ceil((ymax + pad) * s) + 1, self.img.shape[0])
        if x1 <= x0 or y1 <= y0:
            return None
        xs = (np.arange(x0, x1) + 0.5) / s       # pixel centres: a row and a column that broadcast
        ys = (np.arange(y0, y1)[:, None] + 0.5) / s
        return (slice(y0, y1), slice(x0, x1)), xs, ys

    def fill(self, pts: np.ndarray, color) -> None:
        """Fill a closed polygon [n, 2] (even-odd rule)."""
        pts = np.asarray(pts, float)
        if len(pts) < 3 or not np.isfinite(pts).all():
            return
        box = self._box(pts, 0.0)
        if box is None:
            return
        sl, px, py = box
        inside = np.zeros((py.shape[0], px.shape[-1]), bool)
        a, b = pts, np.roll(pts, -1, axis=0)
        for (xa, ya), (xb, yb) in zip(a, b):
            if ya == yb:
                continue
            cross = (ya > py) != (yb > py)
            xi = xa + (py - ya) * (xb - xa) / (yb - ya)
            inside ^= cross & (px < xi)
        self.img[sl][inside] = _u8(color)

    def stroke(self, pts: np.ndarray, color, *, width: float = 2.0, closed: bool = False) -> None:
        """Draw a polyline [n, 2] of ``width`` pixels with round joins."""
        pts = np.asarray(pts, float)
        if len(pts) < 2 or not np.isfinite(pts).all():
            return
        if closed:
            pts = np.vstack([pts, pts[:1]])
        r = width / 2
        rgb = _u8(color)
        xy = pts.tolist()
        for (xa, ya), (xb, yb) in zip(xy[:-1], xy[1:]):      # each segment in its own small box
            box = self._span(min(xa, xb), max(xa, xb), min(ya, yb), max(ya, yb), r + 1)
            if box is None:
                continue
            sl, px, py = box
            dx, dy = xb - xa, yb - ya
            L2 = dx * dx + dy * dy or 1e-12
            t = np.clip(((px - xa) * dx + (py - ya) * dy) / L2, 0, 1)
            hit = (px - xa - t * dx) ** 2 + (py - ya - t * dy) ** 2 <= r * r
            self.img[sl][hit] = rgb

    def rgb(self) -> np.ndarray:
        """[h, w, 3] uint8, box-filtered from the supersampled canvas."""
        s = self.ss
        acc = np.full((self.h, self.w, 3), s * s // 2, np.uint16)
        for dy in range(s):
            for dx in range(s):
                acc += self.img[dy::s, dx::s]
        return (acc // (s * s)).astype(np.uint8)
