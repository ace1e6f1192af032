"""Reading a session's takes on worker processes (``corpus/workers.py``) changes nothing a user
sees: the same takes, the same first error, and a crashed worker only means reading in-process."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.corpus import session as cs
from avdb.errors import InputError


def _same(a, b) -> None:
    assert [t.name for t in a.takes] == [t.name for t in b.takes]
    assert a.content_hash == b.content_hash
    for x, y in zip(a.takes, b.takes):
        assert x.phones == y.phones and x.words == y.words and x.split == y.split
        np.testing.assert_array_equal(x.markers.xyz, y.markers.xyz)
        np.testing.assert_array_equal(x.audio.samples, y.audio.samples)


def test_worker_processes_read_the_same_takes(demo_corpus, monkeypatch):
    here = cs.load_session(demo_corpus)
    monkeypatch.setattr(cs, "PARALLEL_TAKES", 2)
    seen = []
    workers = cs.load_session(demo_corpus, progress=lambda done, total: seen.append((done, total)))
    _same(here, workers)
    n = len(here.takes)
    assert seen == [(k, n) for k in range(n + 1)]      # the bar counts every take, in order


def test_the_first_broken_take_in_order_is_the_one_named(session_copy, monkeypatch):
    folder = session_copy(takes=("neutral", "s001_r1", "s001_r2", "s001_r3", "s002_r1"))
    (folder / "s001_r2.TextGrid").write_text("not a TextGrid\n", encoding="utf-8")
    (folder / "s002_r1.TextGrid").write_text("not a TextGrid either\n", encoding="utf-8")
    monkeypatch.setattr(cs, "PARALLEL_TAKES", 2)
    with pytest.raises(InputError) as e:
        cs.load_session(folder)
    assert "s001_r2.TextGrid" in str(e.value)


@pytest.mark.parametrize("failure", ["crashed", "cannot start"])
def test_a_crashed_worker_means_the_takes_are_read_here(demo_corpus, monkeypatch, failure):
    from concurrent.futures.process import BrokenProcessPool

    from avdb.corpus import workers

    class Broken:
        def map(self, *a, **k):
            raise BrokenProcessPool("a reader died") if failure == "crashed" else OSError("no forkserver")

    here = cs.load_session(demo_corpus)
    used = []
    monkeypatch.setattr(cs, "PARALLEL_TAKES", 2)
    monkeypatch.setattr(workers, "reader_pool", lambda *a, **k: used.append(1) or Broken())
    monkeypatch.setattr(workers, "cores", lambda: 2)
    _same(here, cs.load_session(demo_corpus))
    assert used == [1]
