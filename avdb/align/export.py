"""``avdb export-labels``: the store's phone and word labels as Praat TextGrids.

One ``<take>.TextGrid`` per take (tiers named as the session's ``phone_tier`` / ``word_tier``), so
that labels avdb aligned itself can be inspected and corrected in Praat, then re-imported with
``avdb import SESSION --replace`` (put the files beside the session's WAVs). With ``--session`` the
files go straight into ``out``; otherwise into ``out/<session>/``.
"""

from __future__ import annotations

import json
from pathlib import Path

from avdb.corpus.labels import Interval, write_textgrid
from avdb.errors import StoreError
from avdb.formats.outpath import check_output_folder
from avdb.store import labels_io
from avdb.store.db import Store


def export_labels(store: Store, out: str | Path, *, session: str | None = None) -> dict:
    """Write the TextGrids; returns {"sessions": {name: takes written}, "files": n, "out": path}."""
    out = Path(out)
    with store.connect() as conn:
        rows = labels_io.sessions(conn)
        if session is not None:
            names = [r[1] for r in rows]
            rows = [r for r in rows if r[1] == session]
            if not rows:
                raise StoreError(f"no session {session!r}; there are: {', '.join(names) or 'none'}")
        if not rows:
            raise StoreError("the store holds no sessions — import some first")
        written: dict[str, int] = {}
        for sid, name, config in rows:
            spec = json.loads(config)
            phone_tier, word_tier = spec.get("phone_tier", "phones"), spec.get("word_tier", "words")
            takes = labels_io.session_takes(conn, sid)
            tiers: dict[int, dict[str, list[Interval]]] = {int(k): {} for k in takes["id"]}
            for table, tier in (("phones", phone_tier), ("words", word_tier)):
                for k, labels in labels_io.session_labels(conn, sid, table).items():
                    tiers[k][tier] = [Interval(a, b, lab) for lab, a, b in labels]
            folder = out if session is not None else out / name
            check_output_folder(folder)            # a file in the way is one clear error
            n = 0
            for k, take, dur in zip(takes["id"], takes["name"], takes["duration_s"]):
                t = tiers[int(k)]
                if phone_tier not in t:
                    continue
                xmax = max(float(dur), t[phone_tier][-1].end_s)
                write_textgrid(folder / f"{take}.TextGrid", t, xmax=xmax)
                n += 1
            written[name] = n
    return {"out": str(out), "sessions": written, "files": sum(written.values())}
