"""The README's and the docs' snippets run as written, and the Quick start matches .ci/run."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARKER = "<!-- readme-test -->"
#: Markdown files whose ``<!-- readme-test -->`` snippets run (the README and the docs pages).
SNIPPET_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _snippets(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    blocks = re.split(rf"^{re.escape(MARKER)}$", text, flags=re.M)[1:]  # a marker on its own line
    return [re.search(r"```python\n(.*?)```", block, re.S).group(1) for block in blocks]


def _quick_start_commands() -> list[str]:
    quick = (ROOT / "README.md").read_text().split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.*?)\n```", quick, re.S)


def test_readme_keeps_a_tested_snippet_and_stays_short():
    assert len(_snippets(ROOT / "README.md")) >= 1  # the hand-composed loop
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


@pytest.mark.parametrize(
    "path, index",
    [(path, i) for path in SNIPPET_FILES for i in range(len(_snippets(path)))],
    ids=lambda x: x.name if isinstance(x, Path) else str(x),
)
def test_snippets_run(path, index):
    code = _snippets(path)[index]
    exec(compile(code, str(path.relative_to(ROOT)), "exec"), {"__name__": "readme"})


def test_quick_start_test_command_is_what_ci_runs():
    """The Quick start's second command (install the test extras, run the tests) is what
    ``.ci/run`` does: the same extras and the same pytest command (on two pytest-xdist
    workers, the test extra's)."""
    commands = _quick_start_commands()
    assert len(commands) == 2
    spec, test = re.fullmatch(
        r".*pip install -e (\S+) && (python -m pytest -q -n 2 --dist loadgroup)", commands[1]
    ).groups()
    ci = (ROOT / ".ci" / "run").read_text()
    assert re.search(rf"pip install (--quiet )?-e {re.escape(spec)}$", ci, re.M), spec
    assert re.search(rf"^{re.escape(test)}$", ci, re.M)


def test_quick_start_main_command_runs_as_written(quick_start):
    """The Quick start's `vsdrake run ...` (outputs moved into a temporary folder, run once
    per session: tests/conftest.py) converges on both paper simulations and writes the
    figures it promises."""
    assert quick_start.argv[0] == "run" and "--plots" in quick_start.argv
    assert quick_start.code == 0
    results = quick_start.results
    assert [r["status"] for r in results] == ["converged", "converged"]
    figures = sorted(p.name for p in quick_start.figures.glob("*.png"))
    assert figures == sorted(f"{r['name']}_planned_{k}.png" for r in results
                             for k in ("views", "velocities", "errors", "paths"))
