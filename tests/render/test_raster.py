"""The raster back end keeps no module state: a canvas starts from the image it is given (copied)."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.render import raster


def test_a_canvas_copies_its_start_and_leaves_it_blank():
    empty = raster.blank(40, 20, (0.5, 0.25, 1.0))
    assert empty.shape == (40, 80, 3) and (empty == [128, 64, 255]).all()
    a = raster.Canvas(40, 20, start=empty)
    a.fill(np.array([[5.0, 5.0], [30.0, 5.0], [30.0, 15.0]]), (0.0, 0.0, 0.0))
    b = raster.Canvas(40, 20, start=empty)
    assert (empty == [128, 64, 255]).all() and (b.img == empty).all() and not (a.img == empty).all()
    c = raster.Canvas(40, 20, background=(0.5, 0.25, 1.0))
    assert (c.img == empty).all()
    assert not [k for k in vars(raster) if k.isupper() or k.startswith("_BACK")]      # no module cache


def test_a_start_image_of_another_size_is_refused():
    with pytest.raises(ValueError, match="must be"):
        raster.Canvas(40, 20, start=raster.blank(20, 20))


def _reference(w: int, h: int, ss: int, draw) -> np.ndarray:
    """The supersampled pixels ``draw(px, py)`` covers, tested at every pixel centre of the canvas."""
    ys, xs = np.mgrid[0:h * ss, 0:w * ss]
    return draw((xs + 0.5) / ss, (ys + 0.5) / ss)


def test_strokes_and_fills_cover_exactly_the_pixels_of_their_shapes():
    """Each segment is drawn in its own small box: together they cover the pixels within half the width
    of the polyline, and a fill the pixels inside the polygon (even-odd), as a whole-canvas test finds."""
    w, h, ss, r = 60, 40, 2, 1.5
    line = np.array([[3.2, 4.1], [40.7, 9.9], [22.5, 35.3], [58.9, 38.6]])
    cv = raster.Canvas(w, h, background=(1, 1, 1), ss=ss)
    cv.stroke(line, (0, 0, 0), width=2 * r)

    def near(px, py):
        hit = np.zeros(px.shape, bool)
        for (xa, ya), (xb, yb) in zip(line[:-1], line[1:]):
            dx, dy = xb - xa, yb - ya
            t = np.clip(((px - xa) * dx + (py - ya) * dy) / (dx * dx + dy * dy), 0, 1)
            hit |= (px - xa - t * dx) ** 2 + (py - ya - t * dy) ** 2 <= r * r
        return hit

    assert ((cv.img == 0).all(axis=2) == _reference(w, h, ss, near)).all()
    poly = np.array([[5.0, 5.0], [55.0, 8.0], [30.0, 36.0], [30.0, 12.0], [8.0, 30.0]])
    cv = raster.Canvas(w, h, background=(1, 1, 1), ss=ss)
    cv.fill(poly, (0, 0, 0))

    def inside(px, py):
        odd = np.zeros(px.shape, bool)
        for (xa, ya), (xb, yb) in zip(poly, np.roll(poly, -1, axis=0)):
            if ya != yb:
                odd ^= ((ya > py) != (yb > py)) & (px < xa + (py - ya) * (xb - xa) / (yb - ya))
        return odd

    covered = (cv.img == 0).all(axis=2)
    assert (covered == _reference(w, h, ss, inside)).all() and 0.2 < covered.mean() < 0.8
