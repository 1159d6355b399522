"""The Python requirement in pyproject.toml matches what the code uses (issue: the batch
runner used ProcessPoolExecutor(max_tasks_per_child=...), new in 3.11, under ">=3.10")."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: What the code may use -> the first Python version that has it.
FEATURES = {
    "max_tasks_per_child": (3, 11),  # concurrent.futures.ProcessPoolExecutor
    "import tomllib": (3, 11),
    "ExceptionGroup": (3, 11),
    "except*": (3, 11),
    "TaskGroup": (3, 11),
    "typing import Self": (3, 11),
    "StrEnum": (3, 11),
    "datetime.UTC": (3, 11),
    "add_note(": (3, 11),
}


def _minimum() -> tuple[int, int]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    spec = project["project"]["requires-python"]
    match = re.fullmatch(r">=\s*3\.(\d+)", spec)
    assert match, f"requires-python {spec!r}: expected '>=3.N'"
    return 3, int(match[1])


def _sources() -> list[Path]:
    return sorted(p for d in ("vsdrake", "diagrams", "examples") for p in (ROOT / d).rglob("*.py"))


def test_requires_python_covers_every_feature_the_code_uses():
    minimum = _minimum()
    needed = {}
    for path in _sources():
        text = path.read_text(encoding="utf-8")
        for feature, version in FEATURES.items():
            if feature in text:
                needed.setdefault(feature, (version, path.relative_to(ROOT)))
    too_new = {f: str(p) for f, (v, p) in needed.items() if v > minimum}
    assert not too_new, f"requires-python >= {minimum} but the code uses {too_new}"
    assert "max_tasks_per_child" in needed  # the reason for the requirement is still there


def test_sources_parse_with_the_minimum_grammar_and_tools_agree():
    minimum = _minimum()
    for path in _sources():
        ast.parse(path.read_text(encoding="utf-8"), str(path), feature_version=minimum)
    ruff = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["ruff"]
    assert ruff["target-version"] == f"py{minimum[0]}{minimum[1]}"
    assert sys.version_info[:2] >= minimum
    ci = (ROOT / ".ci" / "run").read_text()
    assert f"sys.version_info < {minimum}" in ci  # CI refuses an older interpreter up front
