"""``.visemes.json``: the 15 Oculus (OVRLipSync) visemes per frame,
``{"fps": f, "visemes": [15 names], "frames": [[15 weights], …]}`` (each frame sums to 1)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from avdb.config import ExportConfig
from avdb.outputs import write_text
from avdb.retarget.mouth import OCULUS_VISEMES


def visemes_of(anim, cfg: ExportConfig = ExportConfig()) -> np.ndarray:
    from avdb.formats.channels import mouth_channels
    from avdb.retarget.mouth import oculus_visemes

    ch = mouth_channels(anim, cfg)
    return oculus_visemes(anim.phones, times=anim.times, jaw_open=ch["jaw_open"], lips_apart=ch["lips_apart"],
                          protrusion=ch["protrusion"], stretch=ch["stretch"], cfg=cfg)


def write_visemes(path: str | Path, anim, *, cfg: ExportConfig = ExportConfig()) -> None:
    V = visemes_of(anim, cfg)
    doc = {"fps": anim.fps, "visemes": list(OCULUS_VISEMES),
           "frames": [[round(float(v), 4) for v in row] for row in V]}
    write_text(path, json.dumps(doc, separators=(",", ":")), encoding="utf-8")
