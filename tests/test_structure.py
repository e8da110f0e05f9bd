"""The code's own limits (issue: one job per module, typed registries): no function in
src/ over 80 lines, numba kernels included (they call jitted helpers), and at most 400
uses of ``Any``. Both were met by hand once and drifted; a test keeps them."""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "stlopt"
LONGEST = 80
MOST_ANY = 400


def _sources() -> list[Path]:
    return sorted(SRC.rglob("*.py"))


def test_no_function_is_longer_than_80_lines() -> None:
    long = []
    for path in _sources():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                if lines > LONGEST:
                    long.append(f"{path.relative_to(SRC)}:{node.lineno} {node.name} ({lines})")
    assert not long, "functions over 80 lines: " + ", ".join(long)


def test_any_is_used_at_most_400_times() -> None:
    count = 0
    for path in _sources():
        tokens = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
        count += sum(t.type == tokenize.NAME and t.string == "Any" for t in tokens)
    assert 0 < count <= MOST_ANY, f"{count} uses of Any in src/"
