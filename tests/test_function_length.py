"""Functions stay under the house limit of about 80 lines (``docs/``: style; issue 16).

Every function and method of the package (``vsdrake/``, ``diagrams/``) and of ``examples/``
is at most :data:`MAX_LINES` lines long, from its ``def`` (decorators excluded) to its last
line, docstring included: a longer one is split by concept.
"""

from __future__ import annotations

import ast
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("vsdrake", "diagrams", "examples")
MAX_LINES = 80


def _long_functions(source: str, max_lines: int = MAX_LINES) -> list[tuple[str, int, int]]:
    """``(qualified name, first line, length)`` of each function in ``source`` longer than
    ``max_lines``."""
    found = []
    todo: list[tuple[str, ast.AST]] = [("", ast.parse(source))]
    while todo:
        prefix, node = todo.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                name = f"{prefix}{child.name}"
                length = child.end_lineno - child.lineno + 1
                if not isinstance(child, ast.ClassDef) and length > max_lines:
                    found.append((name, child.lineno, length))
                todo.append((f"{name}.", child))
    return found


def test_no_function_is_longer_than_the_limit():
    offenders = [
        f"{path.relative_to(ROOT)}:{line} {name} ({length} lines)"
        for folder in FOLDERS
        for path in sorted((ROOT / folder).rglob("*.py"))
        for name, line, length in _long_functions(path.read_text(encoding="utf-8"))
    ]
    assert not offenders, f"functions over {MAX_LINES} lines (split them):\n" + "\n".join(offenders)


def test_the_check_finds_long_functions_and_methods():
    source = textwrap.dedent(
        """
        def short():
            return 1

        class Board:
            def long(self):
                a = 1
                b = 2
                return a + b
        """
    )
    assert _long_functions(source, max_lines=3) == [("Board.long", 6, 4)]
    assert _long_functions(source, max_lines=4) == []
