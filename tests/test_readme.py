"""The README's hand-composed loop runs as written, and the Quick start matches .ci/run."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_snippet_runs():
    text = (ROOT / "README.md").read_text()
    block = text.split("<!-- readme-test -->", 1)[1]
    code = re.search(r"```python\n(.*?)```", block, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {"__name__": "readme"})


def test_quick_start_has_the_two_commands_and_ci_runs_the_tests():
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1]
    blocks = re.findall(r"```bash\n(.*?)```", quick, re.S)
    assert "vsdrake run" in blocks[0] and "--plots" in blocks[0]
    assert "pytest" in blocks[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "pytest" in ci and ".[test" in ci
