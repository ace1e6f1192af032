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
