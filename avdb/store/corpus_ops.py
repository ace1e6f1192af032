"""Corpus bookkeeping in SQL: statistics (``avdb info``), splits (``avdb split``), removal."""

from __future__ import annotations

import sqlalchemy as sa

from avdb.errors import AvdbError, StoreError
from avdb.store import schema as s
from avdb.store.corpus_io import delete_session, invalidate_stats

SPLITS = ("train", "validation", "test", "none")


def corpus_info(conn) -> dict:
    """The numbers of ``avdb info --json`` (DESIGN.md §7)."""
    q = lambda sql: conn.exec_driver_sql(sql).scalar() or 0  # noqa: E731
    takes = {sp: 0 for sp in SPLITS}
    for split, n in conn.exec_driver_sql("SELECT split, count(*) FROM takes GROUP BY split"):
        takes[split] = int(n)
    takes["total"] = sum(takes[sp] for sp in SPLITS)
    inv = {p: int(n) for p, n in conn.exec_driver_sql(
        "SELECT phone, count(*) FROM phones GROUP BY phone ORDER BY count(*) DESC, phone")}
    sessions = [dict(r) for r in conn.execute(sa.text(
        "SELECT s.name, sp.name AS speaker, s.format, s.mocap_rate, s.fapu_source, "
        "(SELECT count(*) FROM takes t WHERE t.session_id = s.id) AS takes "
        "FROM sessions s JOIN speakers sp ON sp.id = s.speaker_id ORDER BY s.id")).mappings()]
    labelled = labelling(conn)
    for row in sessions:
        row["labels"] = labelled.get(row["name"], "none")
    return {"speakers": int(q("SELECT count(*) FROM speakers")), "sessions": int(q("SELECT count(*) FROM sessions")),
            "sentences": int(q("SELECT count(*) FROM sentences")), "takes": takes,
            "phones": int(q("SELECT count(*) FROM phones")),
            "hours": round(float(q("SELECT sum(duration_s) FROM takes")) / 3600.0, 4),
            "mfcc_frames": int(q("SELECT count(*) FROM mfcc_frames")),
            "fap_frames": int(q("SELECT count(*) FROM fap_frames")), "phone_inventory": inv,
            "labels": labelled,
            "session_list": sessions}


def labelling(conn) -> dict[str, str]:
    """Session → how its takes were labelled: 'textgrid', 'aligned', or 'mixed (N aligned, M textgrid)'."""
    per: dict[str, dict[str, int]] = {}
    for name, source, n in conn.exec_driver_sql(
            "SELECT s.name, coalesce(p.source, 'textgrid'), count(DISTINCT t.id) FROM phones p "
            "JOIN takes t ON t.id = p.take_id JOIN sessions s ON s.id = t.session_id GROUP BY ALL"):
        per.setdefault(name, {})[source] = int(n)
    out = {}
    for name, c in per.items():
        out[name] = next(iter(c)) if len(c) == 1 else "mixed (" + ", ".join(
            f"{n} {src}" for src, n in sorted(c.items())) + ")"
    return out


def paper_split(conn, *, test_sentences: int | None = None) -> dict[str, int]:
    """The paper's scheme (DESIGN.md §6): per sentence recorded R ≥ 2 times, repetitions
    1…R−1 train and R validation; sentences already marked test stay test; ``test_sentences``
    moves that many more whole sentences to test (fewest repetitions first, then the last codes).
    Sentences recorded once go to train unless chosen as test; takes without a sentence keep
    their split."""
    rows = conn.execute(sa.text(
        "SELECT t.id, t.sentence_id, t.repetition, t.split, se.code FROM takes t "
        "JOIN sentences se ON se.id = t.sentence_id ORDER BY se.code, t.repetition, t.id")).all()
    by_sentence: dict[int, list] = {}
    for r in rows:
        by_sentence.setdefault(r.sentence_id, []).append(r)
    test = {sid for sid, rs in by_sentence.items() if any(r.split == "test" for r in rs)}
    if test_sentences:
        order = sorted((sid for sid in by_sentence if sid not in test),
                       key=lambda sid: (len(by_sentence[sid]), [-ord(c) for c in by_sentence[sid][0].code]))
        if test_sentences > len(order):
            raise AvdbError(f"--test-sentences {test_sentences}: only {len(order)} sentences can be held out")
        test |= set(order[:test_sentences])
    new: dict[int, str] = {}
    for sid, rs in by_sentence.items():
        if sid in test:
            new.update({r.id: "test" for r in rs})
        elif len(rs) == 1:
            new[rs[0].id] = "train"
        else:
            for k, r in enumerate(rs):
                new[r.id] = "validation" if k == len(rs) - 1 else "train"
    for split in SPLITS:
        ids = [i for i, sp in new.items() if sp == split]
        if ids:
            conn.execute(s.takes.update().where(s.takes.c.id.in_(ids)).values(split=split))
    invalidate_stats(conn)
    return split_counts(conn)


def split_counts(conn) -> dict[str, int]:
    out = {sp: 0 for sp in SPLITS}
    for split, n in conn.exec_driver_sql("SELECT split, count(*) FROM takes GROUP BY split"):
        out[split] = int(n)
    return out


def set_split(conn, take: str, split: str) -> None:
    if split not in SPLITS:
        raise AvdbError(f"--set {take}={split}: split must be one of {', '.join(SPLITS)}")
    ids = [r[0] for r in conn.execute(sa.select(s.takes.c.id).where(s.takes.c.name == take))]
    if not ids:
        raise StoreError(f"--set {take}={split}: no take named {take!r} in the store")
    conn.execute(s.takes.update().where(s.takes.c.id.in_(ids)).values(split=split))
    invalidate_stats(conn)


def remove_session(conn, name: str) -> int:
    row = conn.execute(sa.select(s.sessions.c.id).where(s.sessions.c.name == name)).first()
    if row is None:
        names = [r[0] for r in conn.execute(sa.select(s.sessions.c.name))]
        raise StoreError(f"no session {name!r}; there are: {', '.join(names) or 'none'}")
    return delete_session(conn, int(row[0]))
