"""Media files as phones and editors write them, for the tests that read recordings which are not
WAV: AAC in an .m4a, a video with (or without) its sound track."""

from __future__ import annotations

from fractions import Fraction

import numpy as np


def encode(path, samples: np.ndarray, rate: int, *, video: bool = False, audio: bool = True) -> None:
    """``samples`` as AAC in an MP4-family file (``.m4a`` / ``.mp4``), with a few frames of video if
    ``video``: what a phone or an editor exports."""
    import av

    with av.open(str(path), "w") as out:
        if video:
            vs = out.add_stream("h264", rate=25)
            vs.width, vs.height, vs.pix_fmt = 64, 48, "yuv420p"
        if audio:
            st = out.add_stream("aac", rate=rate, layout="mono")
            for i in range(0, len(samples), 1024):
                f = av.AudioFrame.from_ndarray(samples[None, i:i + 1024].astype(np.float32), format="fltp",
                                               layout="mono")
                f.sample_rate, f.pts, f.time_base = rate, i, Fraction(1, rate)
                out.mux(st.encode(f))
            out.mux(st.encode(None))
        if video:
            for k in range(10):
                frame = av.VideoFrame.from_ndarray(np.full((48, 64, 3), 16 * k, np.uint8), format="rgb24")
                frame.pts = k
                out.mux(vs.encode(frame))
            out.mux(vs.encode(None))
