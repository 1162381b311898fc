"""The direction of the code's dependencies (the brief: data flows one way, services are thin
shells): no import cycle among the modules of common/, services/, bench/ and deploy/ (imports
inside functions count too: they only hide a cycle), and no module of common/ or services/
imports bench or deploy. Read from the source with ``ast``, nothing imported."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("common", "services", "bench", "deploy")


def modules() -> dict[str, Path]:
    out = {}
    for top in PACKAGES:
        for p in sorted((ROOT / top).rglob("*.py")):
            parts = p.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def imported(path: Path, name: str, known: dict[str, Path]) -> set[str]:
    """The known modules ``path`` (module ``name``) imports anywhere in its body. ``from P
    import m`` of a submodule ``m`` is an import of ``P.m``, not of the package ``P``."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in known]
            found.update(subs)
            if len(subs) < len(node.names):
                found.add(mod)
    out = set()
    for mod in found:
        while mod not in known and "." in mod:
            mod = mod.rpartition(".")[0]
        if mod in known and mod != name:
            out.add(mod)
    return out


def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imported(path, name, known) for name, path in known.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in g:
        if root in index:
            continue
        work = [(root, iter(sorted(g[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(g[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_cycle_finder_finds_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_import_reader_sees_function_level_and_relative_imports(tmp_path):
    known = {"p": tmp_path / "p" / "__init__.py", "p.a": tmp_path / "p" / "a.py",
             "p.b": tmp_path / "p" / "b.py", "q": tmp_path / "q.py"}
    src = "from . import b\n\ndef f():\n    import q\n    from p.a import thing\n"
    path = tmp_path / "p" / "a.py"
    path.parent.mkdir()
    path.write_text(src)
    assert imported(path, "p.a", known) == {"p.b", "q"}


def test_no_import_cycles():
    g = graph()
    assert len(g) > 100  # the tree was found
    assert cycles(g) == []


def test_common_and_services_never_import_bench_or_deploy():
    bad = sorted((m, d) for m, deps in graph().items() if m.split(".")[0] in ("common", "services")
                 for d in deps if d.split(".")[0] in ("bench", "deploy"))
    assert bad == []
