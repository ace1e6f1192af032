"""The house rules of DESIGN.md §1 and STYLE.md, checked on the source: every module imports, no
import circle, each layer imports only what it may, and no SQL outside ``avdb/store/``.

The import graph is read from the source (every ``import`` and ``from … import``, inside functions
too, except under ``if TYPE_CHECKING:``, which never runs), so a lazy import counts like any other.
"""

from __future__ import annotations

import ast
import functools
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "avdb"

# layer → the avdb packages/modules it must not import (DESIGN §1, issue 27)
FORBIDDEN = {
    "avdb.select": ("avdb.align", "avdb.formats", "avdb.retarget", "avdb.render", "avdb.corpus", "avdb.synthesis",
                    "avdb.cli"),
    "avdb.retarget": ("avdb.store",),
    "avdb.corpus": ("avdb.featurize",),
    "avdb.featurize": ("avdb.store",),
}
# layer → the only avdb modules outside itself it may import (the bottom of the house)
ONLY = {
    "avdb.store": ("avdb.config", "avdb.errors", "avdb.phones", "avdb.mpeg4"),
    "avdb.mpeg4": (),
    "avdb.levers": (),
    "avdb.errors": (),
    "avdb.config": ("avdb.errors", "avdb.levers", "avdb.mpeg4"),
}
# Known violations other branches of issue 27 remove (the lead deletes an entry when it merges
# them; the test below fails once an entry is no longer needed, so none outlives its fix).
PENDING_IMPORTS = {
}
PENDING_SQL = {
}
SQL = re.compile(r"\bSELECT\b[\s\S]*\bFROM\b|\bINSERT\s+INTO\b|\bUPDATE\s+\w+\s+SET\b|\bDELETE\s+FROM\b"
                 r"|\bCREATE\s+(?:TABLE|VIEW|INDEX)\b|\bALTER\s+TABLE\b")


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                lines.update(range(sub.lineno, (sub.end_lineno or sub.lineno) + 1))
    return lines


def _imports(name: str) -> set[str]:
    """The avdb modules ``name`` imports (resolved to modules of the package)."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _type_checking_lines(tree)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def module_of(dotted: str) -> str | None:
        while dotted and dotted not in MODULES:
            dotted = dotted.rpartition(".")[0]
        return dotted or None

    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(m for a in node.names if a.name.startswith("avdb") and (m := module_of(a.name)))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            if not base.startswith("avdb"):
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                m = sub if sub in MODULES else module_of(base)
                if m:
                    found.add(m)
    found.discard(name)
    return found


@functools.cache
def graph() -> dict[str, set[str]]:
    """Module → the avdb modules it imports (read once, by the first test that needs it, not at
    collection: every pytest-xdist worker collects this file, one runs these tests)."""
    return {m: _imports(m) for m in MODULES}


def _in(module: str, layer: str) -> bool:
    return module == layer or module.startswith(layer + ".")


@pytest.mark.parametrize("name", [m for m in MODULES if not m.endswith("__main__")])
def test_every_module_imports(name):
    importlib.import_module(name)


def test_no_import_circle():
    """No module reaches itself through its imports (Tarjan's strongly connected components)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph()[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(graph()):
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


def _violations() -> set[tuple[str, str]]:
    bad = set()
    for m, deps in graph().items():
        for layer, banned in FORBIDDEN.items():
            if _in(m, layer):
                bad.update((m, b) for d in deps for b in banned if _in(d, b))
        for layer, allowed in ONLY.items():
            if _in(m, layer):
                bad.update((m, d) for d in deps if not _in(d, layer) and not any(_in(d, a) for a in allowed))
    return bad


def _pending(m: str, d: str) -> bool:
    return any(m == pm and _in(d, pd) for pm, pd in PENDING_IMPORTS)


def test_each_layer_imports_only_what_it_may():
    bad = sorted((m, d) for m, d in _violations() if not _pending(m, d))
    assert not bad, "layer rule broken (module → import): " + ", ".join(f"{m} → {d}" for m, d in bad)


def test_no_pending_import_outlives_its_fix():
    bad = _violations()
    stale = [k for k in PENDING_IMPORTS if not any(m == k[0] and _in(d, k[1]) for m, d in bad)]
    assert not stale, f"remove from PENDING_IMPORTS (fixed): {stale}"


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


def sql_strings(name: str) -> list[tuple[int, str]]:
    """(line, text) of every string of module ``name`` that holds SQL (docstrings left out)."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    docs = _docstrings(tree)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):          # an f-string: its text with {…} for each field
            text = "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            text = node.value
        else:
            continue
        if SQL.search(text):
            out.append((node.lineno, text.strip()[:60]))
    return out


def test_sql_lives_only_in_the_store():
    found = {m: sql_strings(m) for m in MODULES if not _in(m, "avdb.store") and m not in PENDING_SQL}
    found = {m: s for m, s in found.items() if s}
    assert not found, "SQL outside avdb/store/ (move it into a named query function of store/*_io.py): " + \
        "; ".join(f"{m}:{line} {text!r}" for m, s in found.items() for line, text in s)


def test_no_pending_sql_outlives_its_fix():
    stale = [m for m in PENDING_SQL if not sql_strings(m)]
    assert not stale, f"remove from PENDING_SQL (no SQL left): {stale}"


def test_the_sql_check_finds_sql():
    """The detector itself: it finds the store's own queries and passes the SQL in a docstring."""
    assert sql_strings("avdb.store.runs_io") and sql_strings("avdb.store.labels_io")
    assert not any("GROUP BY 1" in text for _, text in sql_strings("avdb.cli"))
