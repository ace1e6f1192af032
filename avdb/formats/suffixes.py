"""The output formats a user can ask for by suffix, in words (no imports: the CLI's help reads it)."""

OUT_HELP = ("Output; its suffix picks the format: .fap, .csv, .json (FAPs), .arkit.csv (ARKit, Live Link Face), "
            ".rhubarb.json, .rhubarb.tsv (mouth cues), .visemes.json (Oculus), .glb (glTF face), .mp4 (video).")
FPS_HELP = "Frames per second of the output [default: 75; .arkit.csv 60, .mp4 30]."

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
