"""Writing a synthesized recording (``avdb synth AUDIO``) in the format its file name asks for."""

from __future__ import annotations

from pathlib import Path

from avdb.config import SelectConfig, to_dict


def chosen_units(result, take_names: dict[int, str] | None = None) -> list[dict]:
    """The chosen units of a :class:`avdb.synthesis.synthesizer.FileResult` with source and costs
    (target, join, and the running total of the path up to and including each unit)."""
    u, sel, t = result.units, result.selection, result.targets
    names = take_names or {}
    running = sel.running_cost
    return [{"target_idx": j, "phone": str(t.phone[j]), "start_s": round(float(t.start_s[j]), 4),
             "end_s": round(float(t.end_s[j]), 4), "unit_id": int(sel.unit_id[j]),
             "source_take": names.get(int(u.take_id[r])), "source_take_id": int(u.take_id[r]), "source_start_s": round(float(u.start_s[r]), 4),
             "source_end_s": round(float(u.end_s[r]), 4), "target_cost": round(float(sel.target_cost[j]), 4),
             "join_cost": round(float(sel.join_cost[j]), 4), "running_cost": round(float(running[j]), 4),
             "backoff": int(sel.backoff[j])}
            for j, r in enumerate(sel.rows)]


def write_stream(path, result, cfg: SelectConfig, *, name: str, take_names: dict[int, str] | None = None,
                 audio: str | Path | None = None, store=None, fps: float | None = None, calibration=None,
                 labelling: dict | None = None) -> dict:
    """Write a synthesized recording by the suffix of ``path`` (see :mod:`avdb.formats.animation`);
    ``audio`` is the input recording (its length is the animation's), ``store`` calibrates ARKit
    (or ``calibration``, computed once for many files); ``labelling`` says which front end labelled the
    audio (kept in the ``.json`` output's meta)."""
    from avdb.formats.animation import Animation, format_of, write_animation
    from avdb.formats.suffixes import FORMATS

    suffix = format_of(path)
    t = result.targets
    duration = float(t.end_s[-1]) if len(t.end_s) else float(result.times[-1])
    if audio is not None:
        from avdb.corpus.audio import audio_duration_s

        duration = audio_duration_s(audio, default=duration)
    needs = FORMATS[suffix].needs
    if calibration is None and store is not None and needs & {"calibration", "ranges"}:
        from avdb.calibration import calibration_of
        from avdb.errors import StoreError

        try:
            calibration = calibration_of(store)
        except StoreError:
            if "calibration" in needs:         # the FAP ranges are optional: the stream's own extent serves
                raise
    anim = Animation(name, result.times, result.selection.frames.astype(float),
                     [(str(p), float(a), float(b)) for p, a, b in zip(t.phone, t.start_s, t.end_s)], duration,
                     audio_path=str(audio) if audio is not None else None, calibration=calibration,
                     units=chosen_units(result, take_names), fps=cfg.fps,
                     meta={"config": to_dict(cfg), "backoff_targets": result.backoff_targets,
                           **({"labelling": labelling} if labelling else {})})
    return write_animation(path, anim, fps=fps)
