"""Fixtures of the report tests: the report of the shared demo store's ``paper`` run, rendered once."""

from __future__ import annotations

import pytest

from avdb.reports.render import render_report


@pytest.fixture(scope="session")
def report(built_store, tmp_path_factory):
    """The HTML report of run ``paper`` of the built demo store (index, split and take pages)."""
    store, _ = built_store
    out = tmp_path_factory.mktemp("report")
    render_report(store, out, run="paper")
    return out
