"""Writing a synthesized recording (``avdb synth AUDIO``) in the format its file name asks for."""

from __future__ import annotations

from avdb.config import SelectConfig, to_dict
from avdb.formats.stream import write_stream as _write


def chosen_units(result, take_names: dict[int, str] | None = None) -> list[dict]:
    """The chosen units of a :class:`avdb.select.synth.FileResult` with source and costs."""
    u, sel, t = result.units, result.selection, result.targets
    names = take_names or {}
    return [{"target_idx": j, "phone": str(t.phone[j]), "start_s": round(float(t.start_s[j]), 4),
             "end_s": round(float(t.end_s[j]), 4), "unit_id": int(sel.unit_id[j]),
             "source_take": names.get(int(u.take_id[r])), "source_take_id": int(u.take_id[r]), "source_start_s": round(float(u.start_s[r]), 4),
             "source_end_s": round(float(u.end_s[r]), 4), "target_cost": round(float(sel.target_cost[j]), 4),
             "join_cost": round(float(sel.join_cost[j]), 4), "backoff": int(sel.backoff[j])}
            for j, r in enumerate(sel.rows)]


def write_stream(path, result, cfg: SelectConfig, *, name: str, take_names: dict[int, str] | None = None) -> None:
    _write(path, result.times, result.selection.frames, fps=cfg.fps, name=name,
           units=chosen_units(result, take_names), meta={"config": to_dict(cfg), "backoff_targets": result.backoff_targets})
