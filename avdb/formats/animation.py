"""One synthesized (or recorded) take as every export format needs it, and the one function that
writes it in the format its file name asks for (DESIGN.md §10).

Suffixes: ``.fap`` ``.csv`` ``.json`` (the FAP stream), ``.arkit.csv`` (Live Link Face layout),
``.rhubarb.json`` ``.rhubarb.tsv`` (mouth cues), ``.visemes.json`` (15 Oculus visemes), ``.glb``
(face mesh with two morph targets per FAP, one per direction, and a 0…1 weights animation) and
``.mp4`` (the face drawn frame by frame with the audio).

One frame grid for every format: a file written at ``fps`` has frames at ``k / fps`` for
``k = 0 … floor(duration · fps)`` (:func:`frame_times`), so every file written at one fps has the
same frame count, and no two frames share a time (or a Live Link timecode).
Each format is one entry in the registry :mod:`avdb.formats.suffixes`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from avdb.config import FAP_IDS, ExportConfig
from avdb.errors import AvdbError
from avdb.formats.suffixes import CALIBRATED_SUFFIXES, FORMATS, STREAM_SUFFIXES, SUFFIXES, suffix_of  # noqa: F401


@dataclass(frozen=True)
class Animation:
    """A FAP stream with what the exports need beside it.

    times : [n] s; faps : [n, 15] FAPU (NaN where not captured); phones : (phone, start_s, end_s);
    duration_s : the audio's length; audio_path : the take's sound (None: silent);
    calibration : the store's (:func:`avdb.calibration.calibration_of`; the ARKit mapping's scales
    and each FAP's range, see :mod:`avdb.retarget.calibration`);
    fapu : the speaker's FAPU (mm) for drawing, None for the template face.
    """

    name: str
    times: np.ndarray
    faps: np.ndarray
    phones: list[tuple[str, float, float]]
    duration_s: float
    audio_path: str | None = None
    calibration: dict | None = None
    fapu: dict | None = None
    units: list[dict] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    fps: float | None = None

    def __post_init__(self):
        if self.faps.ndim != 2 or self.faps.shape[1] != len(FAP_IDS) or len(self.times) != len(self.faps):
            raise ValueError(f"faps must be [n, {len(FAP_IDS)}] with one time per frame")


def frame_times(duration_s: float, fps: float) -> np.ndarray:
    """``k / fps`` for ``k = 0 … floor(duration_s · fps)``: the one frame grid of every export
    (the last frame is the last one that starts within the audio)."""
    n = int(np.floor(duration_s * fps + 1e-9)) + 1
    return np.arange(max(n, 1), dtype=float) / fps


def resample(anim: Animation, fps: float) -> Animation:
    """The stream linearly interpolated onto :func:`frame_times` (a FAP stays NaN where it was; the
    first and last frames hold beyond the stream's ends). On its own grid a stream is unchanged."""
    t = frame_times(anim.duration_s, fps)
    if len(anim.times) == len(t) and np.allclose(anim.times, t, rtol=0, atol=1e-9):
        return replace(anim, times=t, fps=float(fps))       # already on the grid: frame for frame
    out = np.full((len(t), anim.faps.shape[1]), np.nan)
    for j in range(anim.faps.shape[1]):
        ok = np.isfinite(anim.faps[:, j])
        if ok.sum() >= 2:
            out[:, j] = np.interp(t, anim.times[ok], anim.faps[ok, j])
        elif ok.any():
            out[:, j] = anim.faps[ok, j][0]
    return replace(anim, times=t, faps=out, fps=float(fps))


def format_of(path: str | Path) -> str:
    """The export suffix of a file name (longest match), or an error listing the choices."""
    name = Path(path).name
    suffix = suffix_of(name)
    low = name.lower()
    for family in {s.rsplit(".", 1)[0] for s in SUFFIXES if s.count(".") > 1}:     # .arkit, .rhubarb, .visemes
        own = [s for s in SUFFIXES if s.startswith(family + ".")]
        if family + "." in low and suffix not in own:   # (o.rhubarb.csv wrote a FAP CSV, silently)
            raise AvdbError(f"-o {path}: a {family} file ends in {' or '.join(own)}; this name would be written "
                            f"as {suffix or 'nothing avdb writes'} — rename it")
    if suffix is not None:
        return suffix
    raise AvdbError(f"-o {path}: the file name must end in one of {', '.join(SUFFIXES)}")


def default_fps(suffix: str, cfg: ExportConfig = ExportConfig()) -> float:
    return FORMATS[suffix].default_fps(cfg)


def write_animation(path: str | Path, anim: Animation, *, fps: float | None = None,
                    cfg: ExportConfig = ExportConfig()) -> dict:
    """Write ``anim`` in the format ``path``'s suffix names, resampled to ``fps`` (default: the
    format's, see :class:`avdb.config.ExportConfig`). Returns ``{"out", "format", "fps", "frames"}``."""
    suffix = format_of(path)
    if fps is not None and fps <= 0:
        raise AvdbError(f"--fps {fps:g}: must be positive")
    rate = float(fps or default_fps(suffix, cfg))
    if FORMATS[suffix].stream and fps is None and anim.fps:
        rate = float(anim.fps)                # the FAP stream at the rate it was synthesized at
    a = resample(anim, rate)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    written = FORMATS[suffix].write(path, a, fps=rate, cfg=cfg)
    frames = len(a.times) if written is None else written
    return {"out": str(path), "format": suffix, "fps": rate, "frames": frames}

