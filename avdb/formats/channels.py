"""The mouth channels the mouth-shape exports (``.arkit.csv``, ``.rhubarb.*``, ``.visemes.json``)
read from an animation: its ARKit weights and four 0…1 summaries of them.

Its own module (not :mod:`avdb.formats.animation`, which dispatches to those writers) so that no
writer imports the module that imports it.
"""

from __future__ import annotations

import numpy as np

from avdb.config import ExportConfig
from avdb.errors import AvdbError


def mouth_channels(anim, cfg: ExportConfig = ExportConfig()) -> dict[str, np.ndarray]:
    """Per-frame 0…1 channels of an :class:`avdb.formats.animation.Animation`: ``arkit`` (the
    [n, 52] weights, lips shut over the phones' closures, :func:`avdb.retarget.mouth.closure_mask`),
    JawOpen, lips apart (JawOpen − MouthClose), protrusion (MouthFunnel + MouthPucker) and corner
    stretch. Needs the animation's ARKit calibration."""
    from avdb.retarget.arkit import ARKIT_NAMES, arkit_weights
    from avdb.retarget.mouth import closure_mask

    if anim.calibration is None:
        raise AvdbError(f"{anim.name}: no ARKit calibration (it comes from the store's training frames)")
    W = arkit_weights(anim.faps, anim.calibration, closed=closure_mask(anim.phones, anim.times, cfg=cfg))

    def ch(name):
        return W[:, ARKIT_NAMES.index(name)]
    return {"arkit": W, "jaw_open": ch("JawOpen"), "lips_apart": ch("JawOpen") - ch("MouthClose"),
            "protrusion": ch("MouthFunnel") + ch("MouthPucker"),
            "stretch": 0.5 * (ch("MouthStretchLeft") + ch("MouthStretchRight"))}
