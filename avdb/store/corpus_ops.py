"""Corpus bookkeeping in SQL: statistics (``avdb info``), splits (``avdb split``), removal."""

from __future__ import annotations

import sqlalchemy as sa

from avdb.config import SPLITS
from avdb.errors import AvdbError, StoreError
from avdb.store import schema as s
from avdb.store.summary import corpus_info, labelling  # noqa: F401  (re-exported)


def paper_split(conn, *, test_sentences: int | None = None) -> dict[str, int]:
    """The paper's scheme (DESIGN.md §6): per sentence recorded R ≥ 2 times, repetitions
    1…R−1 train and R validation.

    ``test_sentences`` is the number of whole sentences held out as test *in all*: sentences
    already marked test (in ``takes.tsv`` or by ``--set``) count towards it and stay test, and
    the rest are chosen fewest repetitions first, then the last codes. Sentences recorded once
    go to train unless chosen as test; takes without a sentence keep their split."""
    rows = conn.execute(sa.text(
        "SELECT t.id, t.sentence_id, t.repetition, t.split, se.code FROM takes t "
        "JOIN sentences se ON se.id = t.sentence_id ORDER BY se.code, t.repetition, t.id")).all()
    by_sentence: dict[int, list] = {}
    for r in rows:
        by_sentence.setdefault(r.sentence_id, []).append(r)
    test = {sid for sid, rs in by_sentence.items() if any(r.split == "test" for r in rs)}
    more = (test_sentences or 0) - len(test)
    if more > 0:
        order = sorted((sid for sid in by_sentence if sid not in test),
                       key=lambda sid: (len(by_sentence[sid]), [-ord(c) for c in by_sentence[sid][0].code]))
        if more > len(order):
            raise AvdbError(f"--test-sentences {test_sentences}: the store has only {len(by_sentence)} sentences "
                            f"(and every other one must keep training takes)")
        test |= set(order[:more])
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


def assign_splits(conn, *, scheme: str = "paper", test_sentences: int | None = None,
                  assignments: list[str] = ()) -> dict[str, int]:
    """``avdb split``: ``TAKE=SPLIT`` assignments when given, else the ``scheme``; the counts after."""
    if scheme != "paper":
        raise AvdbError(f"--scheme {scheme!r}: the only scheme is 'paper' (use --set for manual splits)")
    if test_sentences is not None and test_sentences < 0:
        raise AvdbError(f"--test-sentences {test_sentences}: give 0 or more")
    if not assignments:
        return paper_split(conn, test_sentences=test_sentences)
    for item in assignments:
        take, sep, sp = item.partition("=")
        if not sep:
            raise AvdbError(f"--set {item!r}: write TAKE=SPLIT")
        set_split(conn, take, sp)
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


def sessions_of_takes(conn, takes: list[str] | None = None) -> list[dict]:
    """Session rows, all of them or those holding any of the named ``takes``."""
    q = sa.select(s.sessions).order_by(s.sessions.c.id)
    if takes:
        q = q.where(s.sessions.c.id.in_(sa.select(s.takes.c.session_id).where(s.takes.c.name.in_(takes))))
    return [dict(r) for r in conn.execute(q).mappings()]


def aligned_takes(conn, session_id: int) -> int:
    """How many of a session's phones avdb labelled itself (``phones.source = 'aligned'``)."""
    return int(conn.exec_driver_sql("SELECT count(*) FROM phones p JOIN takes t ON t.id = p.take_id "
                                    "WHERE t.session_id = ? AND p.source = 'aligned'", (session_id,)).scalar())


def take_names(conn, take_ids) -> dict[int, str]:
    """take id → take name, for the given ids."""
    ids = sorted({int(t) for t in take_ids})
    if not ids:
        return {}
    return {int(i): str(n) for i, n in conn.execute(sa.select(s.takes.c.id, s.takes.c.name)
                                                   .where(s.takes.c.id.in_(ids)))}


def invalidate_stats(conn) -> None:
    """Forget derived statistics (cost medians …): splits or features changed."""
    conn.execute(s.stats_cache.delete())


def remove_session(conn, name: str) -> int:
    from avdb.store.corpus_io import delete_session  # (numpy: not needed by info / split)

    row = conn.execute(sa.select(s.sessions.c.id).where(s.sessions.c.name == name)).first()
    if row is None:
        names = [r[0] for r in conn.execute(sa.select(s.sessions.c.name))]
        raise StoreError(f"no session {name!r}; there are: {', '.join(names) or 'none'}")
    n = delete_session(conn, int(row[0]))
    conn.exec_driver_sql("DELETE FROM speakers WHERE id NOT IN (SELECT speaker_id FROM sessions)")
    conn.exec_driver_sql("DELETE FROM sentences WHERE id NOT IN "
                         "(SELECT sentence_id FROM takes WHERE sentence_id IS NOT NULL)")
    return n
