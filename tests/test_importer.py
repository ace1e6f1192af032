"""avdb.importer: planning sessions from command-line paths, and corpus files of several speakers."""

from __future__ import annotations

import shutil

import pytest

from avdb.importer import import_paths, plan_imports
from tests.conftest import REAL

HPRC_M01 = REAL / "hprc" / "M01_B01_S01_R01_N.mat"
HPRC_F01 = REAL / "hprc-F01" / "F01_B01_S01_R01_N.mat"
needs_hprc = pytest.mark.skipif(not (HPRC_M01.exists() and HPRC_F01.exists()), reason="no HPRC samples")


@needs_hprc
def test_files_of_several_speakers_are_one_session_each(tmp_path, store):
    f01 = tmp_path / "F01_B01_S01_R02_F.mat"          # a second F01 file (a repetition) beside the others
    shutil.copy(HPRC_F01, f01)
    paths = [HPRC_F01, f01, HPRC_M01]
    jobs = plan_imports(paths, "hprc")
    assert [len(j.files) for j in jobs] == [2, 1]
    results = list(import_paths(store, paths, fmt="hprc"))
    assert [(r.session, r.status, r.takes) for r in results] == [("hprc-F01", "imported", 2),
                                                                  ("hprc-M01", "imported", 1)]
    with store.connect() as conn:
        assert conn.exec_driver_sql("SELECT count(*) FROM speakers").scalar() == 2
    again = list(import_paths(store, paths, fmt="auto"))       # the same files again: nothing to do
    assert [r.status for r in again] == ["unchanged", "unchanged"]


def test_session_folders_are_one_job_each(demo_corpus):
    jobs = plan_imports([demo_corpus, demo_corpus], "auto")
    assert [(j.fmt, j.path) for j in jobs] == [("session", demo_corpus)] * 2


def test_remove_forgets_speakers_and_sentences(store, demo_corpus):
    from avdb.store.corpus_ops import corpus_info, remove_session

    list(import_paths(store, [demo_corpus]))
    with store.begin() as conn:
        remove_session(conn, "demo")
        info = corpus_info(conn)
    assert (info["speakers"], info["sessions"], info["sentences"], info["takes"]["total"]) == (0, 0, 0, 0)
