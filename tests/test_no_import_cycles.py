"""No import circles between the platform's modules (issue 25): every import, function-level ones
included, read from the source with `ast`, as a module graph; its strongly connected components
of more than one module are the circles. The scopes where circles are still open are listed
below with who opens them; any other circle fails, naming its modules."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ckf", "study", "analysis")

#: where circles are still open, each with who opens them: a circle found must lie wholly inside
#: one of these module scopes (a package prefix). Everything else is covered: the log, the study's
#: design (protocol, counterbalance, recorded), replay, export, the CLI, and any circle that
#: crosses from one scope into another. When a scope has no circle left, delete its entry.
STILL_OPEN: dict[str, str] = {
    "ckf.": "issue 25 step 4 (no helper yet; the physics helpers are changing these modules now): the goal "
            "modules, held, planning, world, task_check, scenes, robot, chain_ik call back into each other",
}


def still_open(circle: frozenset[str]) -> bool:
    """The circle lies wholly inside one scope of STILL_OPEN."""
    return any(all(m.startswith(scope) for m in circle) for scope in STILL_OPEN)


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Module name -> file, for every module of the platform's packages."""
    out = {}
    for pkg in PACKAGES:
        for p in sorted((root / pkg).rglob("*.py")):
            parts = p.relative_to(root).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def import_graph(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the platform modules it imports anywhere in its file (the most specific module an
    import names: `from a.b import c` is a.b.c when that is a module, else a.b)."""
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        named: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                named.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    here = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = ".".join(here[:len(here) - node.level + 1] + ([base] if base else []))
                named.update(f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names)
        deps = set()
        for d in named:
            while d and d not in mods:
                d = d.rpartition(".")[0]
            if d and d != name:
                deps.add(d)
        graph[name] = deps
    return graph


def circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[frozenset[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(frozenset(comp))
    return out


def test_the_finder_finds_a_circle_through_a_function_level_import(tmp_path):
    pkg = tmp_path / "study"
    (pkg / "log").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "counterbalance.py").write_text("def f():\n    from study.log import H\n")  # a name: via study.log
    (pkg / "log" / "__init__.py").write_text("from study.log.history import H\n")
    (pkg / "log" / "history.py").write_text("from . import records\ndef g():\n    from study.counterbalance import A\n")
    (pkg / "log" / "records.py").write_text("import json\n")
    found = circles(import_graph(modules(tmp_path)))
    assert found == [frozenset({"study.counterbalance", "study.log", "study.log.history"})]
    assert not still_open(found[0])  # the log's circle is covered, not allowed


def test_no_import_circles_but_those_still_open():
    found = circles(import_graph(modules()))
    new = [c for c in found if not still_open(c)]
    assert not new, "import circles (break each: move what both sides need into a module of its own, or let " \
                    "the caller build it):\n" + "\n".join(" <-> ".join(sorted(c)) for c in new)


def test_the_log_reads_nothing_of_the_study_design():
    """study.log reads raw start records; callers build the Protocol and the Assignment (study.recorded)."""
    graph = import_graph(modules())
    log = {m for m in graph if m == "study.log" or m.startswith("study.log.")}
    reach = {d for m in log for d in graph[m] if not d.startswith("study.log")}
    assert not reach & {"study.protocol", "study.counterbalance", "study.recorded"}, reach
