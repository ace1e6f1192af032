"""Small helpers for the words avdb prints (one place, so every message agrees)."""

from __future__ import annotations


def plural(n: int, word: str, many: str | None = None) -> str:
    """``plural(1, "take")`` → ``"1 take"``; ``plural(3, "take")`` → ``"3 takes"``."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def listing(items, *, most: int = 8) -> str:
    """``a, b, c`` — at most ``most`` items, then ``… (+N more)``."""
    items = list(items)
    shown = ", ".join(map(str, items[:most]))
    return shown + (f", … (+{len(items) - most} more)" if len(items) > most else "")


def counted(n: int, fmt: str, fps: float) -> str:
    """What an output holds: ``"311 frames at 75 fps"``, or for mouth cues (Rhubarb), which are
    events rather than frames, ``"41 cues, timed on a 75 fps grid"``."""
    if "rhubarb" in fmt:
        return f"{plural(n, 'cue')}, timed on a {fps:g} fps grid"
    return f"{plural(n, 'frame')} at {fps:g} fps"
