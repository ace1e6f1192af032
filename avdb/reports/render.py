"""``avdb report``: static, self-contained HTML pages from the store (jinja2, autoescape on).

Pages: ``index.html`` (corpus, config, runs, Table 2 with baselines, sweeps), one
``split-<name>.html`` per split, one ``take-<slug>.html`` per take (FAP plots, unit timeline,
lip/jaw player with the take's audio copied to ``audio/``). File names are slugs, never names
from the store, and every write is checked to stay inside the output folder.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from avdb.errors import InputError
from avdb.formats.outpath import check_output_folder
from avdb.mpeg4 import FAP_COLUMNS, FAP_IDS, FAP_NAMES
from avdb.reports import context as ctx
from avdb.reports.svg import fap_plot, sweep_chart
from avdb.store import corpus_io, runs_io
from avdb.store.db import Store

TEMPLATES = Path(__file__).parent / "templates"


def environment():
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), autoescape=True,
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["cc"] = lambda v: "–" if v is None else f"{v:.3f}"
    env.globals["asset"] = lambda name: (TEMPLATES / name).read_text(encoding="utf-8")
    return env


def _safe_write(out: Path, name: str, text: str) -> Path:
    """Write one page; refuses (as an :class:`InputError`) a page path that leads outside ``out``
    (a symlink planted in the folder) or is a folder."""
    path = (out / name).resolve()
    if out.resolve() not in path.parents:
        raise InputError(out / name, "is a link that leads outside the report folder; refusing to write there",
                         fix="remove the link, or pass a fresh -o folder")
    if path.is_dir():
        raise InputError(out / name, "is a folder where a page should go", fix="remove it, or pass a fresh -o folder")
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(out / name, f"cannot write the page ({exc.strerror or exc})") from None
    return path


def render_report(store: Store, out: str | Path, *, run: str | None = None) -> Path:
    """Write the report for run ``run`` (default: newest) into ``out``; returns index.html."""
    out = Path(out)
    env = environment()
    with store.connect() as conn:
        row = runs_io.run_row(conn, run)          # no run: nothing is written, not even a folder
        check_output_folder(out, subfolders=("audio",))   # a file in the way is one clear error
        rid = int(row["id"])
        columns, table, means = ctx.eval_table(conn, rid, row["name"])
        summaries = ctx.run_summaries(conn)
        split_pages = []
        for split in ("validation", "test"):
            takes = ctx.take_list(conn, rid, split)
            if not takes:
                continue
            split_pages.append({"name": split, "takes": len(takes), "page": f"split-{split}.html"})
            for t in takes:
                page = take_page(conn, rid, row["name"], split, t, out)
                _safe_write(out, t["page"], env.get_template("take.html").render(page=page))
                t["cc_mean"] = page.player.get("cc_mean")
            sp = ctx.SplitPage(f"{split} — {row['name']}", split, row["name"], takes, table,
                               [c for c in columns if c[0].endswith(":" + split)])
            _safe_write(out, f"split-{split}.html", env.get_template("split.html").render(page=sp))
        corpus = ctx.corpus_summary(conn)
        not_captured = [f"#{f} {FAP_NAMES[f]}" for f, r in zip(FAP_IDS, table) if not r.captured]
        index = ctx.IndexPage("avdb report", corpus, {"name": row["name"], "created_at": str(row["created_at"])},
                              json.loads(row["config_json"]), summaries, columns, table, means, split_pages,
                              {k: sweep_chart(v) for k, v in ctx.sweeps(summaries).items()}, not_captured,
                              ctx.ablation_rows(summaries, means), ctx.perceptual_rows(conn, rid),
                              ctx.tuned_summary(conn), ceiling=_ceiling(conn), live=ctx.live_sweep(conn))
    return _safe_write(out, "index.html", env.get_template("index.html").render(page=index))


def take_page(conn, run_id: int, run_name: str, split: str, take: dict, out: Path) -> ctx.TakePage:
    from avdb.evaluate.metrics import cc, nanmean

    rec, syn = ctx.take_frames(conn, run_id, take["id"])
    R = np.column_stack([rec[c] for c in FAP_COLUMNS])
    S = np.column_stack([syn[c] for c in FAP_COLUMNS]) if len(syn["t_s"]) else np.full_like(R, np.nan)
    # a FAP the take's capture lacks has nothing to compare with: no synthesized curve, no player motion
    captured = np.isfinite(R).any(axis=0)
    S = np.where(captured[None, :], S, np.nan)
    syn = {**syn, **{c: S[:, j] for j, c in enumerate(FAP_COLUMNS)}}
    plots = []
    per_fap = cc(S, R) if len(S) == len(R) else np.full(15, np.nan)
    for j, f in enumerate(FAP_IDS):
        p = fap_plot(rec["t_s"], R[:, j], syn["t_s"], S[:, j])
        p.update({"fap": f, "name": FAP_NAMES[f],
                  "cc": None if not np.isfinite(per_fap[j]) else float(per_fap[j])})
        plots.append(p)
    units = runs_io.run_units(conn, run_id, take["id"])
    rows = []
    dur = max(take["duration_s"], 1e-6)
    sources = sorted(set(map(str, units["source"])))
    for i in range(len(units["target_idx"])):
        rows.append({"idx": int(units["target_idx"][i]), "label": str(units["label"][i]),
                     "unit_phone": str(units["unit_phone"][i]), "start": float(units["start_s"][i]),
                     "end": float(units["end_s"][i]), "source": str(units["source"][i]),
                     "src_start": float(units["src_start"][i]), "src_end": float(units["src_end"][i]),
                     "target_cost": float(units["target_cost"][i]), "join_cost": float(units["join_cost"][i]),
                     "running_cost": _finite(units["running_cost"][i]), "backoff": int(units["backoff"][i]),
                     "x": round(100 * float(units["start_s"][i]) / dur, 3),
                     "w": round(100 * float(units["end_s"][i] - units["start_s"][i]) / dur, 3),
                     "hue": (sources.index(str(units["source"][i])) * 47) % 360})
    audio = copy_audio(conn, take, out)
    from avdb.render.face import is_midsagittal, player_geometry, uncrossed

    face = ctx.session_player(conn, take["id"])
    drawn = {k: {**d, **dict(zip(FAP_COLUMNS, uncrossed(M, face["fapu"]).T))}      # the lips never cross
             for k, d, M in (("recorded", rec, R), ("synth", syn, S))}
    player = {**face, "geometry": player_geometry(),
              "midsagittal": bool(len(R)) and is_midsagittal(R), "recorded": ctx.stream_json(drawn["recorded"]),
              "synth": ctx.stream_json(drawn["synth"]),
              "cc_mean": nanmean(per_fap) if np.isfinite(per_fap).any() else None}
    return ctx.TakePage(f"{take['name']} — {run_name}", take["name"], split, run_name, take["text"], audio,
                        plots, rows, rows, player)


def _ceiling(conn) -> dict | None:
    """A demo store's headroom (avdb.corpus.demo.ceiling), None elsewhere."""
    from avdb.corpus.demo.ceiling import stored_ceiling

    return stored_ceiling(conn)


def _finite(v) -> float | None:
    """A stored cost, or None where the store has none (units chosen before issue 27: NULL)."""
    v = float(v)
    return v if np.isfinite(v) else None


def copy_audio(conn, take: dict, out: Path) -> str | None:
    src = corpus_io.take_audio_path(conn, take["id"])
    if not src or not Path(src).exists():
        return None
    name = f"audio/{ctx.slug(take['name'])}.wav"
    dest = (out / name).resolve()
    if out.resolve() not in dest.parents or dest.is_dir():
        return None
    if Path(src).suffix.lower() == ".mat":           # HPRC keeps its audio inside the .mat
        from avdb.corpus.audio import write_wav
        from avdb.render.video import hprc_listening_audio

        write_wav(dest, *hprc_listening_audio(src))
    else:
        shutil.copyfile(src, dest)
    return name
