"""Issue 29: `avdb tune` on a store that cannot be tuned says what is missing. A one-take store
was told to "run `avdb split` first", which cannot help: there is no repetition to hold out."""

from __future__ import annotations

import pytest

from tests.cli_runner import run_avdb


def imported(store, session_copy, demo_corpus, takes, name, *, tsv=True):
    """``takes`` of the demo imported (with their rows of takes.tsv, which names their sentences)."""
    from avdb.importer import import_path

    folder = session_copy(takes, name=name)
    if tsv:
        lines = (demo_corpus / "takes.tsv").read_text(encoding="utf-8").splitlines()
        rows = [lines[0]] + [ln for ln in lines[1:] if ln.split("\t")[0] in takes]
        (folder / "takes.tsv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    import_path(store, folder)
    return store


def tune_error(store, *split_args) -> str:
    assert run_avdb("split", *split_args, "--db", store.path).returncode == 0
    store.close()
    r = run_avdb("tune", "--db", store.path)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    return r.stderr


@pytest.mark.parametrize("tsv, held", [(True, "2 takes: its 1 sentence is recorded once"),
                                       (False, "2 takes: no take records a sentence")])
def test_a_one_take_store_is_told_to_import_a_repetition(store, session_copy, demo_corpus, tsv, held):
    imported(store, session_copy, demo_corpus, ("neutral", "s001_r1"), "one", tsv=tsv)
    msg = tune_error(store)
    assert "no validation takes" in msg and held in msg, msg
    assert "import at least two takes of one sentence" in msg and "run `avdb split` first" not in msg


def test_repetitions_without_a_validation_take_are_told_to_split(store, session_copy, demo_corpus):
    imported(store, session_copy, demo_corpus, ("neutral", "s001_r1", "s001_r2"), "two")
    msg = tune_error(store, "--set", "s001_r2=train")
    assert "1 sentence is recorded more than once — run `avdb split`" in msg, msg
