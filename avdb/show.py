"""How each command's result reads on a terminal (the text beside ``--json``).

Pure functions from the dicts and result objects the library returns to lines of text; the CLI
prints what they return. Keeping them here keeps ``cli.py`` to parsing and calling.
"""

from __future__ import annotations

from avdb.wording import plural


def _lowpass(session: dict) -> str:
    """How a session's markers were filtered before its FAPs were computed."""
    from avdb.featurize.lowpass import filters

    hz = session.get("lowpass_hz")
    if hz is None:
        return "markers unfiltered (stored before avdb low-passed them: `avdb featurize` does)"
    if not filters(session["mocap_rate"], hz):
        return "markers unfiltered"
    return f"markers low-passed at {hz:g} Hz"


def info(d: dict, store_path) -> str:
    t = d["takes"]
    lines = [f"store {store_path}",
             f"{plural(d['speakers'], 'speaker')}, {plural(d['sessions'], 'session')}, "
             f"{plural(d['sentences'], 'sentence')}",
             f"takes {t['total']} (train {t['train']}, validation {t['validation']}, test {t['test']}, "
             f"none {t['none']}), {d['hours']:.3f} hours",
             f"{plural(d['phones'], 'phone')}, {d['mfcc_frames']} MFCC frames, {d['fap_frames']} FAP frames"]
    for s in d["session_list"]:
        lines.append(f"  session {s['name']} (speaker {s['speaker']}, {s['format']}, {plural(s['takes'], 'take')}, "
                     f"{s['mocap_rate']:g} Hz, {_lowpass(s)}, FAPU: {s['fapu_source']}, labels: {s['labels']})")
    if d["phone_inventory"]:
        lines.append("phone inventory: " + " ".join(f"{p}:{n}" for p, n in d["phone_inventory"].items()))
    return "\n".join(lines)


def split_counts(counts: dict) -> str:
    return "takes: " + ", ".join(f"{k} {v}" for k, v in counts.items())


def synth_split(r, split: str) -> str:
    return (f"run {r.run!r}: synthesized {plural(r.takes, split + ' take')} ({r.speech_s:.1f} s of speech) in "
            f"{r.seconds:.2f} s ({r.speech_s / max(r.seconds, 1e-9):.1f}x real time); "
            f"{plural(r.backoff_targets, 'target')} used back-off")


def ablation(res: dict) -> str:
    """Validation and test CC of each ablation point, with bilabial closure and lag per split."""
    lines = [f"{'method':<28} validation  test   closure val/test  lag val/test"]
    for name, r in res.items():
        p = r.get("perceptual") or {}
        cl = "/".join("-" if (p.get(s) or {}).get("bilabial_closure") is None
                      else f"{p[s]['bilabial_closure']:.2f}" for s in ("validation", "test"))
        lg = "/".join(str((p.get(s) or {}).get("lag_frames", "-")) for s in ("validation", "test"))
        lines.append(f"{name:<28} {_cc(r.get('validation'))}       {_cc(r.get('test'))}  {cl:>16}  {lg:>12}")
    return "\n".join(lines)


def tune(res: dict) -> str:
    """``avdb tune``: the search table, then the chosen default."""
    return search_table(res["search"]) + "\n" + tune_summary(res)


def search_table(table: list[dict]) -> str:
    """The search as a plain-text table (rounded for printing)."""
    f = lambda v: "   -  " if v is None else f"{v:6.3f}"  # noqa: E731
    lines = [f"{'round':>5}  {'lever':<18} {'value':>7}  {'val CC':>6}  {'closure':>7}  {'lag':>3}  chosen"]
    for r in table:
        v = "" if r["value"] is None else f"{r['value']:g}"
        lag = "-" if r.get("lag_frames") is None else str(r["lag_frames"])
        lines.append(f"{r['round']:>5}  {r['lever']:<18} {v:>7}  {f(r['cc'])}  {f(r.get('bilabial_closure'))}  "
                     f"{lag:>3}  {'*' if r['chosen'] else ''}")
    return "\n".join(lines)


def tune_summary(res: dict) -> str:
    """One line: the configuration ``avdb tune`` chose and its validation CC."""
    from avdb.levers import LEVER_NAMES

    cfg = res["config"]
    on = ", ".join(f"{k}={cfg[k]:g}" for k in ("alpha", "candidates") + LEVER_NAMES
                   if k in ("alpha", "candidates") or cfg.get(k))
    return (f"default avdb configuration of this store (validation CC "
            f"{_cc(res['validation']['cc']).strip()}): {on} ({res['seconds']:.0f} s)")


def sweep(res: dict) -> str:
    lines = [f"{res['key']:>10}  validation  test"]
    lines += [f"{row['value']:>10}  {_cc(row.get('validation'))}       {_cc(row.get('test'))}" for row in res["points"]]
    return "\n".join(lines)


def labels(res: dict) -> str:
    return (f"{res['split']}: {plural(res['takes'], 'take')}, {plural(res['boundaries'], 'boundary', 'boundaries')}: "
            f"{100 * res['within_20ms']:.1f}% within 20 ms, {100 * res['within_50ms']:.1f}% within 50 ms; "
            f"recognition phone error rate {100 * res['phone_error_rate']:.1f}%; "
            f"forced alignment {res['aligner_x_realtime']}x, recognition {res['recognizer_x_realtime']}x real time\n"
            "FAP CC from labels: " + ", ".join(f"{k} {v:.3f}" for k, v in res["cc"].items()))


def sql_rows(columns: list[str], rows: list[tuple]) -> str:
    """An aligned text table of a query result."""
    cells = [[("NULL" if v is None else str(v)) for v in r] for r in rows]
    widths = [max([len(c)] + [len(r[j]) for r in cells]) for j, c in enumerate(columns)]
    line = lambda vals: "  ".join(v.ljust(w) for v, w in zip(vals, widths)).rstrip()  # noqa: E731
    out = [line(columns), line(["-" * w for w in widths])] + [line(r) for r in cells]
    out.append(f"({plural(len(rows), 'row')})")
    return "\n".join(out)


def _cc(v) -> str:
    return "  -  " if v is None else f"{v:.3f}"


def reference_labels(res: dict, reference) -> str:
    def line(r):
        return (f"{plural(r['boundaries'], 'boundary', 'boundaries')}: {100 * r['within_20ms']:.1f}% within 20 ms, "
                f"{100 * r['within_50ms']:.1f}% within 50 ms, mean error {r['mean_ms']:.1f} ms")
    lines = [f"{plural(res['takes'], 'take')} against {reference}: {line(res)}; "
             f"{res['unmatched_phones']} of {res['reference_phones']} reference phones unmatched"]
    lines += [f"  labels from {src}: {line(r)}" for src, r in res["by_source"].items()]
    if res.get("by_class"):
        lines.append("  per phone class (mean drift of the phones' starts / ends, + = later than the reference):")
        lines += [f"    {c:<14} {line(r)}; starts {r['start_ms']:+.1f} ms, ends {r['end_ms']:+.1f} ms"
                  for c, r in res["by_class"].items()]
    return "\n".join(lines)


def exported_labels(res: dict, out, session: str | None) -> str:
    from pathlib import Path

    return "\n".join(f"wrote {plural(n, 'TextGrid')} of session {name!r} to {out if session else Path(out) / name}"
                     for name, n in res["sessions"].items())


def sql_csv(columns: list[str], rows: list[tuple]) -> str:
    """A query result as CSV: a header row, then the rows (NULL as an empty field)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows(rows)
    return buf.getvalue().rstrip("\n")
