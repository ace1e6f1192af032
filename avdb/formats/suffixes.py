"""The output formats, one entry each: {suffix: writer, default frame rate, what it needs}.

Every command that writes an animation reads this registry: ``avdb synth -o`` (one recording, a
batch's ``--format``), ``avdb export``, the output-path checks and the CLI's help text. A format's
writer is imported only when a file of it is written (this module loads no numpy, PyAV or glTF
code: the CLI's ``--help`` reads it).

``needs``: ``"ranges"`` — the store's FAP ranges from its calibration, when it has one; ``"calibration"`` — the store's ARKit calibration (the mouth-shape formats retarget
through ARKit weights); ``"audio"`` — the take's sound is muxed in when there is one; ``"phones"``
— the mouth cues and visemes read the phones beside the FAPs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from avdb.config import ExportConfig


def _stream(path, a, *, fps: float, cfg: ExportConfig):
    from avdb.formats.stream import write_stream

    write_stream(path, a.times, a.faps, fps=fps, name=a.name, units=a.units, meta=a.meta)


def _arkit(path, a, *, fps: float, cfg: ExportConfig):
    from avdb.formats.arkit_csv import write_arkit_csv

    write_arkit_csv(path, a, cfg=cfg)


def _rhubarb(path, a, *, fps: float, cfg: ExportConfig) -> int:
    from avdb.formats.rhubarb import write_rhubarb

    return write_rhubarb(path, a, cfg=cfg)


def _visemes(path, a, *, fps: float, cfg: ExportConfig):
    from avdb.formats.visemes import write_visemes

    write_visemes(path, a, cfg=cfg)


def _glb(path, a, *, fps: float, cfg: ExportConfig):
    from avdb.formats.glb import write_glb

    write_glb(path, a)


def _mp4(path, a, *, fps: float, cfg: ExportConfig) -> int:
    from avdb.render.video import write_mp4

    return write_mp4(path, a, fps=fps, cfg=cfg)


@dataclass(frozen=True)
class OutputFormat:
    """One output format. ``write(path, animation, fps=, cfg=)`` writes an
    :class:`avdb.formats.animation.Animation` already on its frame grid and returns the number of
    frames (or cues) written, or None for one per frame."""

    suffix: str
    what: str                        # in words, for the help text
    write: Callable
    fps_field: str = "fps"           # the ExportConfig field holding its default frame rate
    needs: frozenset[str] = frozenset()
    stream: bool = False             # the FAP stream itself: written frame for frame as synthesized (no --fps)

    def default_fps(self, cfg: ExportConfig = ExportConfig()) -> float:
        return float(getattr(cfg, self.fps_field))


FORMATS: dict[str, OutputFormat] = {f.suffix: f for f in (
    OutputFormat(".fap", "FAPs (MPEG-4 FAP file)", _stream, stream=True),
    OutputFormat(".csv", "FAPs (CSV)", _stream, stream=True),
    OutputFormat(".json", "FAPs (JSON, with the chosen units)", _stream, stream=True),
    OutputFormat(".arkit.csv", "ARKit, Live Link Face", _arkit, "arkit_fps", frozenset({"calibration"})),
    OutputFormat(".rhubarb.json", "mouth cues", _rhubarb, needs=frozenset({"calibration", "phones"})),
    OutputFormat(".rhubarb.tsv", "mouth cues", _rhubarb, needs=frozenset({"calibration", "phones"})),
    OutputFormat(".visemes.json", "Oculus visemes", _visemes, needs=frozenset({"calibration", "phones"})),
    OutputFormat(".glb", "glTF face", _glb, needs=frozenset({"ranges"})),   # the store's FAP ranges, when it has them
    OutputFormat(".mp4", "video", _mp4, "video_fps", frozenset({"audio"})),
)}

# Longest suffix first, so ``x.arkit.csv`` is ARKit, not CSV (the order :func:`format_of` tries).
SUFFIXES: tuple[str, ...] = tuple(sorted(FORMATS, key=lambda s: (-s.count("."), list(FORMATS).index(s))))
STREAM_SUFFIXES: tuple[str, ...] = tuple(s for s, f in FORMATS.items() if f.stream)
CALIBRATED_SUFFIXES: tuple[str, ...] = tuple(s for s, f in FORMATS.items() if "calibration" in f.needs)
# … and those that read it where the store has one (the .glb scales its targets to the FAP ranges)
READS_CALIBRATION: tuple[str, ...] = tuple(s for s, f in FORMATS.items() if f.needs & {"calibration", "ranges"})


def suffix_of(name: str) -> str | None:
    """The format suffix a file name ends in (longest match), or None."""
    low = name.lower()
    return next((s for s in SUFFIXES if low.endswith(s) and len(low) > len(s)), None)


def _help() -> tuple[str, str]:
    groups: dict[str, list[str]] = {}
    for s, f in FORMATS.items():
        groups.setdefault(f.what.split(" (")[0], []).append(s)
    out = "Output; its suffix picks the format: " + ", ".join(
        f"{', '.join(ss)} ({what})" for what, ss in groups.items()) + "."
    default = ExportConfig()
    own = [f"{s} {f.default_fps(default):g}" for s, f in FORMATS.items() if f.fps_field != "fps"]
    fps = f"Frames per second of the output [default: {default.fps:g}; {', '.join(own)}]."
    return out, fps


OUT_HELP, FPS_HELP = _help()

FPS_RANGE = (1.0, 1000.0)   # frames per second an output may have (a video's 1e9 fps is 28 GiB of frames)


def check_fps(value, *, flag: str = "--fps") -> float:
    """``value`` as frames per second: a finite number in :data:`FPS_RANGE`, else one
    :class:`avdb.errors.ConfigError` naming ``flag``. Every command and mode checks ``--fps`` here."""
    import math

    from avdb.errors import ConfigError

    lo, hi = FPS_RANGE
    try:
        fps = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{flag} {value!r}: not a number — give frames per second from {lo:g} to {hi:g}") from None
    if not math.isfinite(fps) or not lo <= fps <= hi:
        raise ConfigError(f"{flag} {fps:g}: frames per second must be a finite number from {lo:g} to {hi:g}")
    return fps


def fps_option(value: float | None) -> float | None:
    """The ``--fps`` option's callback (None: the format's default)."""
    return None if value is None else check_fps(value)
