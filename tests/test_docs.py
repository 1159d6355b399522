"""The documentation the code and the README cite is in the repository."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
           *sorted(ROOT.joinpath("vsdrake").rglob("*.py")),
           *sorted(ROOT.joinpath("diagrams").glob("*.py"))]
#: Markdown files vsdrake writes (outputs, not documentation).
OUTPUTS = {"report.md", "sweep.md", "OUT/sweep.md"}


def test_every_cited_markdown_file_exists():
    """`docs/method.md`, `README.md`, ... cited anywhere must exist (relative to the root or
    to the citing file); nothing may point to design notes outside the repository."""
    missing = []
    for path in SOURCES:
        text = path.read_text(encoding="utf-8")
        for cited in set(re.findall(r"[\w./-]*\w\.md\b", text)) - OUTPUTS:
            if not ((ROOT / cited).exists() or (path.parent / cited).exists()):
                missing.append(f"{path.relative_to(ROOT)} cites {cited}")
    assert not missing, missing


def test_method_sections_cited_in_docstrings_exist():
    """`docs/method.md §N` citations name a section that exists."""
    sections = set(re.findall(r"^## (\d+)\. ", (ROOT / "docs" / "method.md").read_text(),
                              re.M))
    bad = []
    for path in SOURCES:
        for group in re.findall(r"method\.md\)?((?:,? ?§\d+(?:[-–]§?\d+)?)+)",
                                path.read_text(encoding="utf-8")):
            for n in re.findall(r"\d+", group):
                if n not in sections:
                    bad.append(f"{path.relative_to(ROOT)}: §{n}")
    assert not bad, bad
