"""``avdb export``: a stored run's takes in any export format (DESIGN.md §10).

Each take of the run becomes an :class:`avdb.formats.animation.Animation` (its synthesized
frames, its phones, its audio and duration, the session's FAPU and the store's ARKit
calibration) and is written by the one suffix router, :func:`avdb.formats.animation.write_animation`.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from avdb.config import FAP_COLUMNS, ExportConfig
from avdb.errors import StoreError
from avdb.formats.animation import Animation, format_of, write_animation
from avdb.formats.outpath import check_output_file, check_output_parent
from avdb.formats.suffixes import READS_CALIBRATION, check_fps
from avdb.store import runs_io
from avdb.store.db import Store
from avdb.store.frames_io import phones_by_take
from avdb.wording import listing


def safe_name(name: str) -> str:
    """A take name as a file-name part ([A-Za-z0-9_.-], never a path)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-.") or "take"


def run_animations(store: Store, run: str, *, take: str | None = None, calibrate: bool = True) -> list[Animation]:
    """The run's takes (or the one named ``take``) as animations, in take-name order."""
    calibration = None
    if calibrate:
        from avdb.calibration import calibration_of

        calibration = calibration_of(store)
    with store.connect() as conn:
        rid = int(runs_io.run_row(conn, run)["id"])
        takes = runs_io.run_take_faces(conn, rid)
        names = [str(n) for n in takes["name"]]
        if take is not None:
            if take not in names:
                raise StoreError(f"run {run!r} has no take {take!r}; it has: {listing(names, most=12) or 'none'}")
            keep = [names.index(take)]
        else:
            keep = list(range(len(names)))
        if not keep:
            raise StoreError(f"run {run!r} holds no synthesized takes")
        ids = [int(takes["id"][i]) for i in keep]
        frames = runs_io.frames_of(conn, "synth_frames", f"run_id = ? AND take_id IN ({', '.join('?' * len(ids))})",
                                   (rid, *ids))
        phones = phones_by_take(conn, f"t.id IN ({', '.join('?' * len(ids))})", ids)
        run_fps = runs_io.run_config(conn, rid).get("fps")
    out = []
    for i, tid in zip(keep, ids):
        m = frames["take_id"] == tid
        faps = np.column_stack([frames[c][m] for c in FAP_COLUMNS]).astype(float)
        t = frames["t_s"][m].astype(float)
        dt = float(np.median(np.diff(t))) if len(t) > 2 else None
        mns, mw = takes["fapu_mns"][i], takes["fapu_mw"][i]
        fapu = {k: float(v) for k, v in (("MNS", mns), ("MW", mw)) if v is not None and np.isfinite(v)}
        out.append(Animation(names[i], t, faps, phones.get(tid, []), float(takes["duration_s"][i]),
                             audio_path=str(takes["audio_path"][i]), calibration=calibration, fapu=fapu or None,
                             fps=(1.0 / dt) if dt else run_fps, meta={"run": run, "take": names[i]}))
    return out


def export_run(store: Store, run: str, out: str | Path, *, take: str | None = None, fps: float | None = None,
               cfg: ExportConfig = ExportConfig()) -> list[dict]:
    """Write run ``run``'s takes to ``out`` in the format its suffix names.

    With ``take``, ``out`` is that take's file. Without it, every take of the run is written
    beside ``out`` as ``<stem>_<take><suffix>``. Returns one ``{"take", "out", "format", "fps",
    "frames"}`` per file."""
    suffix = format_of(out)
    if fps is not None:
        fps = check_fps(fps)
    out = Path(out)               # the checks of `synth -o`, before any work (the folder; then each file)
    if take is not None:
        check_output_file(out, suffixes=None)
    else:
        check_output_parent(out)
    anims = run_animations(store, run, take=take, calibrate=suffix in READS_CALIBRATION)
    paths = []
    for a in anims:
        if take is not None:
            paths.append(out)
        else:
            stem = out.name[: -len(suffix)]
            paths.append(check_output_file(out.with_name(f"{stem}_{safe_name(a.name)}{suffix}"), suffixes=None))
    return [{"take": a.name, **write_animation(path, a, fps=fps, cfg=cfg)} for a, path in zip(anims, paths)]


def export_text(results: list[dict]) -> str:
    """One line per written file."""
    from avdb.wording import counted

    return "\n".join(f"wrote {r['out']}: take {r['take']}, {counted(r['frames'], r['format'], r['fps'])}"
                     for r in results)
