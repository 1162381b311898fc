"""Functions small enough to read (the brief: none over ~80 lines), read with ``ast``: numba
kernels are exempt (one loop nest is clearer whole)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 80


def long_functions(root: Path = ROOT) -> list[tuple[str, str, int]]:
    """(path, name, lines) of every function over :data:`MAX_LINES` lines that is not a numba
    kernel, in common/, services/, bench/ and deploy/."""
    out = []
    for top in ("common", "services", "bench", "deploy"):
        for p in sorted((root / top).rglob("*.py")):
            for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
                if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    continue
                lines = node.end_lineno - node.lineno + 1
                jitted = any("jit" in ast.unparse(d) for d in node.decorator_list)
                if lines > MAX_LINES and not jitted:
                    out.append((str(p.relative_to(root)), node.name, lines))
    return out


def test_the_reader_measures_a_long_function_and_spares_a_kernel(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "m.py").write_text(
        f"def long():\n{body}\n\n\n@njit\ndef kernel():\n{body}\n\n\ndef short():\n    pass\n")
    assert long_functions(tmp_path) == [("common/m.py", "long", MAX_LINES + 1)]


def test_no_function_over_80_lines():
    assert long_functions() == []
