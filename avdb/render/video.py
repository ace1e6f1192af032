"""``.mp4``: the face drawn frame by frame (front view left, profile right, so protrusion — FAPs
16/17 — shows), with the take's audio; H.264 + AAC through PyAV.

A midsagittal capture (no lateral FAP) has no front view to draw: its frames show the profile
alone, centred (the same rule as the report's player).
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

from avdb.config import ExportConfig
from avdb.errors import AvdbError, InputError
from avdb.outputs import atomic_output
from avdb.render.face import FRONT, PROFILE, control_displacements, is_midsagittal, pose, speaker_scale, uncrossed
from avdb.render.raster import Canvas, blank

SKIN, LINE, LIP, MOUTH, GUIDE = (0.97, 0.93, 0.90), (0.20, 0.20, 0.22), (0.80, 0.38, 0.36), (0.25, 0.08, 0.10), \
    (0.80, 0.80, 0.80)


class View:
    """mm → pixels for one panel: ``axes`` picks the mm coordinates drawn as screen x and y."""

    def __init__(self, neutral: list[np.ndarray], axes: tuple[int, int], box: tuple[float, float, float, float],
                 *, margin: float = 0.12, flip_x: bool = False):
        pts = np.vstack([p[:, list(axes)] for p in neutral])
        lo, hi = pts.min(0), pts.max(0)
        span = np.maximum(hi - lo, 1e-6) * (1 + 2 * margin)
        x0, y0, w, h = box
        self.k = min(w / span[0], h / span[1])
        self.c_mm = (lo + hi) / 2
        self.c_px = np.array([x0 + w / 2, y0 + h / 2])
        self.axes, self.flip_x = axes, flip_x

    def __call__(self, p: np.ndarray) -> np.ndarray:
        q = (p[:, list(self.axes)] - self.c_mm) * self.k
        q[:, 1] = -q[:, 1]                                   # screen y grows downward
        if self.flip_x:
            q[:, 0] = -q[:, 0]
        return q + self.c_px


def render_frames(faps: np.ndarray, *, fapu: dict | None = None, size: tuple[int, int] = (960, 480),
                  midsagittal: bool | None = None):
    """Yield one [h, w, 3] uint8 image per FAP frame [n, 15]."""
    w, h = size
    scale = speaker_scale(fapu)
    mid = is_midsagittal(faps) if midsagittal is None else midsagittal
    D = control_displacements(uncrossed(faps, fapu), fapu or {})     # drawn lips never cross (issue 25)
    zero = np.zeros((1,) + D.shape[1:])
    front0 = [pose(o, zero, scale)[0] for o in FRONT]
    prof0 = [pose(o, zero, scale)[0] for o in PROFILE]
    # the front view shows the face's left on the viewer's right (MPEG-4 +x), the profile looks right
    front = View(front0, (0, 1), (0, 0, w / 2, h), flip_x=False)
    side = View(prof0, (2, 1), (w / 4, 0, w / 2, h) if mid else (w / 2, 0, w / 2, h))
    front.k = side.k = min(front.k, side.k)               # one scale: both views the same size
    lw = max(1.5, h / 200)
    empty = blank(w, h, SKIN)                              # one background, copied by every frame
    for i in range(len(D)):
        cv = Canvas(w, h, start=empty)
        Di = D[i:i + 1]
        if not mid:
            outer, inner, jaw, nose = (front(pose(o, Di, scale)[0]) for o in FRONT)
            cv.stroke(jaw, LINE, width=lw)
            cv.stroke(nose, LINE, width=lw)
            cv.fill(outer, LIP)
            cv.fill(inner, MOUTH)
            cv.stroke(outer, LINE, width=lw, closed=True)
            cv.stroke(inner, LINE, width=lw * 0.7, closed=True)
            cv.stroke(np.array([[w / 2, h * 0.05], [w / 2, h * 0.95]]), GUIDE, width=1)
        upper, lower = (side(pose(o, Di, scale)[0]) for o in PROFILE)
        cv.stroke(upper, LINE, width=lw * 1.3)
        cv.stroke(lower, LINE, width=lw * 1.3)
        cv.fill(np.vstack([upper[-3:], lower[:3]]), MOUTH)          # the gap between the lips
        yield cv.rgb()


def hprc_listening_audio(path: str | Path, *, peak: float = 0.9) -> tuple[np.ndarray, int]:
    """The speech an HPRC ``.mat`` keeps inside itself, scaled so its largest sample is ``peak``
    of full scale (its recorded level is arbitrary): [n] float64 samples and the rate. The video's
    sound and the report's audio copy both play this."""
    from avdb.corpus.adapters.hprc import hprc_audio

    x, sr = hprc_audio(path)
    return x / max(1e-9, float(np.abs(x).max())) * peak, int(sr)


def load_audio(path: str | None) -> tuple[np.ndarray, int] | None:
    """Mono float samples and rate of a take's audio (``.wav`` or HPRC's ``.mat``); None without one."""
    if not path:
        return None
    if not Path(path).exists():
        raise InputError(path, "the take's audio file is missing; the video needs its sound",
                         fix="put the file back where it was imported from (or re-import the session)")
    if Path(path).suffix.lower() == ".mat":
        x, sr = hprc_listening_audio(path)
        return x.astype(np.float32), sr
    from avdb.corpus.audio import read_samples

    x, sr = read_samples(path)                     # WAV, FLAC …, or an .m4a / a video's sound (PyAV)
    return x.mean(axis=1), int(sr)


def write_mp4(path: str | Path, anim, *, fps: float, cfg: ExportConfig = ExportConfig()) -> int:
    """Encode ``anim`` (already on the ``fps`` grid) as H.264 video + AAC audio; returns frames.

    Frame k shows time k / fps, for k = 0 … floor(duration · fps) (the frame grid of every export,
    :func:`avdb.formats.animation.frame_times`); the audio is padded or cut to the duration."""
    faps = anim.faps                      # one frame per time of the grid (the caller resampled it)
    n = len(faps)
    if n == 0:
        raise AvdbError(f"-o {path}: no frames to encode")
    w, h = (int(v) // 2 * 2 for v in cfg.video_size)
    audio = load_audio(anim.audio_path)
    rate = Fraction(fps).limit_denominator(1001)
    with atomic_output(path) as tmp:
        _encode(tmp, anim, faps, audio, rate=rate, size=(w, h), path=path)
    return n


def _encode(tmp: Path, anim, faps: np.ndarray, audio, *, rate: Fraction, size: tuple[int, int], path) -> None:
    """Encode into the temporary file ``tmp`` (of output ``path``)."""
    import av

    w, h = size
    try:
        container = av.open(str(tmp), mode="w", format="mp4")
    except OSError:
        raise                    # (atomic_output says it in one line, naming -o)
    except Exception as exc:
        raise AvdbError(f"-o {path}: cannot write ({exc})") from None
    with container:
        vs = container.add_stream("libx264", rate=rate)
        vs.width, vs.height, vs.pix_fmt = w, h, "yuv420p"
        vs.options = {"crf": "20", "preset": "veryfast"}
        as_ = None
        if audio is not None:
            samples, sr = audio
            sr_out = sr if sr in (16000, 22050, 24000, 32000, 44100, 48000) else 48000
            if sr_out != sr:
                from avdb.corpus.audio import resample as _res

                samples = _res(samples, sr, sr_out)
            m = int(round(anim.duration_s * sr_out))
            samples = np.pad(samples[:m], (0, max(0, m - len(samples)))).astype(np.float32)
            as_ = container.add_stream("aac", rate=sr_out)
            as_.layout = "mono"
        for img in render_frames(faps, fapu=anim.fapu, size=(w, h)):
            frame = av.VideoFrame.from_ndarray(img, format="rgb24")
            for p in vs.encode(frame):
                container.mux(p)
        for p in vs.encode():
            container.mux(p)
        if as_ is not None:
            chunk = 1024
            for a in range(0, len(samples), chunk):
                fr = av.AudioFrame.from_ndarray(samples[None, a:a + chunk], format="fltp", layout="mono")
                fr.sample_rate = sr_out
                fr.pts = a
                for p in as_.encode(fr):
                    container.mux(p)
            for p in as_.encode():
                container.mux(p)
