"""Split bookkeeping (``avdb split``) in plain DuckDB SQL, so the command starts without SQLAlchemy.

Every function takes a DuckDB connection, or a SQLAlchemy connection of the store (its DuckDB
connection is used, inside the caller's transaction).
"""

from __future__ import annotations

from collections.abc import Sequence

from avdb.config import SPLITS
from avdb.errors import AvdbError, StoreError
from avdb.store.db import duck as _duck
from avdb.store.stats import invalidate as invalidate_stats


def paper_split(conn, *, test_sentences: int | None = None) -> dict[str, int]:
    """The paper's scheme (DESIGN.md §6): per sentence recorded R ≥ 2 times, repetitions
    1…R−1 train and R validation.

    ``test_sentences`` is the number of whole sentences held out as test *in all*: sentences
    already marked test (in ``takes.tsv`` or by ``--set``) count towards it and stay test, and
    the rest are chosen fewest repetitions first, then the last codes. Sentences recorded once
    go to train unless chosen as test; takes without a sentence keep their split."""
    duck = _duck(conn)
    rows = duck.execute("SELECT t.id, t.sentence_id, t.split, se.code FROM takes t "
                        "JOIN sentences se ON se.id = t.sentence_id ORDER BY se.code, t.repetition, t.id").fetchall()
    by_sentence: dict[int, list[tuple]] = {}
    for r in rows:
        by_sentence.setdefault(r[1], []).append(r)
    test = {sid for sid, rs in by_sentence.items() if any(r[2] == "test" for r in rs)}
    more = (test_sentences or 0) - len(test)
    if more > 0:
        order = sorted((sid for sid in by_sentence if sid not in test),
                       key=lambda sid: (len(by_sentence[sid]), [-ord(c) for c in by_sentence[sid][0][3]]))
        if more >= len(order):         # (every sentence held out: nothing left to train on)
            raise AvdbError(f"--test-sentences {test_sentences}: the store has {len(by_sentence)} sentences, "
                            f"and at least one must keep training takes")
        test |= set(order[:more])
    new: dict[int, str] = {}
    for sid, rs in by_sentence.items():
        if sid in test:
            new.update({r[0]: "test" for r in rs})
        elif len(rs) == 1:
            new[rs[0][0]] = "train"
        else:
            for k, r in enumerate(rs):
                new[r[0]] = "validation" if k == len(rs) - 1 else "train"
    was = {r[0]: r[2] for r in rows}
    changed = {i: sp for i, sp in new.items() if was[i] != sp}
    for split in SPLITS:
        ids = [i for i, sp in changed.items() if sp == split]
        if ids:
            duck.execute(f"UPDATE takes SET split = ? WHERE id IN ({', '.join('?' * len(ids))})", [split, *ids])
    if changed:                       # the same split again keeps what was derived from it
        invalidate_stats(duck)
    return split_counts(duck)


def assign_splits(conn, *, scheme: str = "paper", test_sentences: int | None = None,
                  assignments: Sequence[str] = ()) -> dict[str, int]:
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
    for split, n in _duck(conn).execute("SELECT split, count(*) FROM takes GROUP BY split").fetchall():
        out[split] = int(n)
    return out


def set_split(conn, take: str, split: str) -> None:
    if split not in SPLITS:
        raise AvdbError(f"--set {take}={split}: split must be one of {', '.join(SPLITS)}")
    duck = _duck(conn)
    if not duck.execute("SELECT count(*) FROM takes WHERE name = ?", [take]).fetchone()[0]:
        raise StoreError(f"--set {take}={split}: no take named {take!r} in the store")
    duck.execute("UPDATE takes SET split = ? WHERE name = ?", [split, take])
    invalidate_stats(duck)



def repetition_counts(conn) -> dict[str, int]:
    """What tuning and evaluation need of a split: takes, sentences, sentences recorded more than
    once, and the takes per split (``train``, ``validation``, ``test``, ``none``)."""
    duck = _duck(conn)
    takes, sentences, repeated = duck.execute(
        "SELECT (SELECT count(*) FROM takes), count(*), count(*) FILTER (WHERE n > 1) FROM "
        "(SELECT sentence_id, count(*) AS n FROM takes WHERE sentence_id IS NOT NULL GROUP BY sentence_id)").fetchone()
    return {"takes": int(takes), "sentences": int(sentences), "repeated": int(repeated), **split_counts(duck)}
