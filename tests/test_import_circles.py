"""No import circles in the runner's parts (study/session) or the browser front end (study/teach).

Every import statement counts, also those under `if TYPE_CHECKING:` and inside functions: a
circle hidden behind TYPE_CHECKING still ties the modules together (issue 25). The graph is read
from the source with `ast`, so the test also fails for a circle that Python happens to resolve.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module_names(package: str) -> dict[str, Path]:
    base = ROOT / package.replace(".", "/")
    out = {}
    for p in base.rglob("*.py"):
        rel = p.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = p
    return out


def _imports(path: Path, name: str, known: dict[str, Path]) -> set[str]:
    """The modules of `known` that module `name` imports (the most specific one each names)."""
    is_pkg = path.name == "__init__.py"
    here = name if is_pkg else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([mod] if mod else []))
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


def circles(package: str) -> list[list[str]]:
    """The import circles among `package`'s modules: strongly connected components of two or more."""
    known = _module_names(package)
    graph = {m: _imports(p, m, known) for m, p in known.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                found.append(sorted(comp))

    for m in sorted(graph):
        if m not in index:
            visit(m)
    return found


def test_the_session_and_the_front_end_have_no_import_circles():
    assert circles("study.session") == []
    assert circles("study.teach") == []


def test_a_circle_behind_type_checking_is_found(tmp_path, monkeypatch):
    """The checker itself: two modules importing each other, one only for types, are a circle."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg.b import B\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.a import A\nB = 1\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    assert circles("pkg") == [["pkg.a", "pkg.b"]]
