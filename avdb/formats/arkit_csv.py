"""ARKit blendshapes in Epic's Live Link Face CSV layout (what Unreal, Blender add-ons and
MotionBuilder scripts read).

``Timecode,BlendShapeCount,`` the 52 ARKit names, then 9 head and eye rotations (radians). One row
per frame; ``BlendShapeCount`` is 61 on every row; weights and rotations with 10 decimals.
``Timecode`` is ``HH:MM:SS:FF.fff``: FF is the frame within the second at the timecode rate (60
in Live Link Face), ``.fff`` the fraction of that frame in thousandths.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from avdb.config import ExportConfig
from avdb.outputs import write_text
from avdb.retarget.arkit import ARKIT_NAMES

ROTATIONS: tuple[str, ...] = ("HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
                              "RightEyeYaw", "RightEyePitch", "RightEyeRoll")
HEADER: tuple[str, ...] = ("Timecode", "BlendShapeCount") + ARKIT_NAMES + ROTATIONS
BLENDSHAPE_COUNT = len(ARKIT_NAMES) + len(ROTATIONS)   # 61


def timecode(t_s: float, *, rate: float = 60.0) -> str:
    """``HH:MM:SS:FF.fff`` of a time in seconds at timecode ``rate`` frames per second."""
    frames_total = t_s * rate
    whole = int(np.floor(frames_total + 1e-9))
    frac = int(round((frames_total - whole) * 1000))
    if frac >= 1000:
        whole, frac = whole + 1, 0
    rate_i = int(round(rate))
    secs, ff = divmod(whole, rate_i)
    hh, rest = divmod(secs, 3600)
    mm, ss = divmod(rest, 60)
    return f"{hh:02d}:{mm:02d}:{ss:02d}:{ff:02d}.{frac:03d}"


def arkit_rows(times: np.ndarray, weights: np.ndarray, *, timecode_fps: float = 60.0) -> str:
    """The CSV text: header and one row per frame (rotations 0: the head is not animated)."""
    lines = [",".join(HEADER)]
    zeros = ",".join(["0.0000000000"] * len(ROTATIONS))
    for t, w in zip(times, np.clip(weights, 0.0, 1.0)):
        lines.append(f"{timecode(float(t), rate=timecode_fps)},{BLENDSHAPE_COUNT},"
                     + ",".join(f"{v:.10f}" for v in w) + "," + zeros)
    return "\n".join(lines) + "\n"


def write_arkit_csv(path: str | Path, anim, *, cfg: ExportConfig = ExportConfig()) -> None:
    from avdb.formats.channels import mouth_channels

    W = mouth_channels(anim, cfg)["arkit"]
    write_text(path, arkit_rows(anim.times, W, timecode_fps=cfg.timecode_fps), encoding="utf-8")
