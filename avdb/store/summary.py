"""Plain DuckDB reads of the store (no SQLAlchemy, so the commands that need only them start fast):
``avdb info``'s summary and cached statistics."""

from __future__ import annotations

from avdb.config import SPLITS
from avdb.store.db import duck


def corpus_info(conn) -> dict:
    """The numbers of ``avdb info --json`` (DESIGN.md §7). ``conn``: a DuckDB connection
    (:meth:`Store.read`) or a SQLAlchemy one."""
    conn = duck(conn)

    def rows(sql: str) -> list[tuple]:
        return conn.execute(sql).fetchall()

    def q(sql: str):
        return rows(sql)[0][0] or 0

    takes = {sp: 0 for sp in SPLITS}
    for split, n in rows("SELECT split, count(*) FROM takes GROUP BY split"):
        takes[split] = int(n)
    takes["total"] = sum(takes[sp] for sp in SPLITS)
    inv = {p: int(n) for p, n in rows("SELECT phone, count(*) FROM phones GROUP BY phone "
                                      "ORDER BY count(*) DESC, phone")}
    cols = ("name", "speaker", "format", "mocap_rate", "fapu_source", "takes", "config_json")
    sessions = [dict(zip(cols, r)) for r in rows(
        "SELECT s.name, sp.name AS speaker, s.format, s.mocap_rate, s.fapu_source, "
        "(SELECT count(*) FROM takes t WHERE t.session_id = s.id) AS takes, s.config_json "
        "FROM sessions s JOIN speakers sp ON sp.id = s.speaker_id ORDER BY s.id")]
    labelled = labelling(conn)
    for row in sessions:
        row["labels"] = labelled.get(row["name"], "none")
        # the marker low-pass its FAPs were computed with (None: stored before avdb had one)
        row["lowpass_hz"] = _json_field(row.pop("config_json"), "lowpass_hz")
    return {"speakers": int(q("SELECT count(*) FROM speakers")), "sessions": int(q("SELECT count(*) FROM sessions")),
            "sentences": int(q("SELECT count(*) FROM sentences")), "takes": takes,
            "phones": int(q("SELECT count(*) FROM phones")),
            "hours": round(float(q("SELECT sum(duration_s) FROM takes")) / 3600.0, 4),
            "mfcc_frames": int(q("SELECT count(*) FROM mfcc_frames")),
            "fap_frames": int(q("SELECT count(*) FROM fap_frames")), "phone_inventory": inv,
            "labels": labelled,
            "session_list": sessions}


def _json_field(text: str | None, key: str):
    import json

    try:
        return json.loads(text or "{}").get(key)
    except (ValueError, AttributeError):
        return None


def labelling(conn) -> dict[str, str]:
    """Session → how its takes were labelled: 'textgrid', 'aligned', or 'mixed (N aligned, M textgrid)'.
    ``conn``: a DuckDB connection or a SQLAlchemy one."""
    conn = duck(conn)
    per: dict[str, dict[str, int]] = {}
    for name, source, n in conn.execute(
            "SELECT s.name, coalesce(p.source, 'textgrid'), count(DISTINCT t.id) FROM phones p "
            "JOIN takes t ON t.id = p.take_id JOIN sessions s ON s.id = t.session_id GROUP BY ALL ORDER BY 1, 2").fetchall():
        per.setdefault(name, {})[source] = int(n)
    out = {}
    for name, c in sorted(per.items()):
        out[name] = next(iter(c)) if len(c) == 1 else "mixed (" + ", ".join(
            f"{n} {src}" for src, n in sorted(c.items())) + ")"
    return out


def tuned_config(conn, method: str) -> dict | None:
    """The configuration ``avdb tune`` stored for ``method`` (a dict of SelectConfig fields), or None.
    A plain DuckDB read, so a cold one-file ``avdb synth`` loads no SQLAlchemy."""
    import json

    row = duck(conn).execute("SELECT config_json FROM tuned_configs WHERE method = ?", [method]).fetchone()
    return None if row is None else json.loads(row[0])
