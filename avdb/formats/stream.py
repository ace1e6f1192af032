"""CSV and JSON export of a synthesized FAP stream."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from avdb.config import FAP_COLUMNS
from avdb.outputs import write_text


def write_csv(path: str | Path, times: np.ndarray, faps: np.ndarray) -> None:
    """``t_s, fap3 … fap60`` (FAPU); empty fields where a FAP is not captured."""
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([times, faps]), fmt=["%.4f"] + ["%.3f"] * faps.shape[1], delimiter=",")
    write_text(path, "t_s," + ",".join(FAP_COLUMNS) + "\n" + buf.getvalue().replace("nan", ""),
               encoding="utf-8")


def write_json(path: str | Path, times: np.ndarray, faps: np.ndarray, units: list[dict], meta: dict) -> None:
    """The stream plus the chosen units (source take, times, costs) and run metadata."""
    def clean(v):
        return None if not np.isfinite(v) else round(float(v), 3)

    doc = {**meta, "fps": meta.get("fps"), "faps": list(FAP_COLUMNS),
           "frames": [{"t_s": round(float(t), 4), "fap": [clean(v) for v in row]} for t, row in zip(times, faps)],
           "units": units}
    write_text(path, json.dumps(doc, indent=1), encoding="utf-8")


def write_stream(path: str | Path, times: np.ndarray, faps: np.ndarray, *, fps: float, name: str,
                 units: list[dict], meta: dict) -> None:
    """Write by suffix: ``.fap`` (MPEG-4), ``.csv`` or ``.json``."""
    from avdb.errors import AvdbError
    from avdb.formats.fap import write_fap

    suffix = Path(path).suffix.lower()
    if suffix == ".fap":
        write_fap(path, faps, fps=fps, name=name)
    elif suffix == ".csv":
        write_csv(path, times, faps)
    elif suffix == ".json":
        write_json(path, times, faps, units, {**meta, "fps": fps, "name": name})
    else:
        raise AvdbError(f"-o {path}: use a .fap, .csv or .json file name")
