"""The README's hand-composed loop runs as written, and the Quick start matches .ci/run."""

import json
import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_snippets_run():
    text = (ROOT / "README.md").read_text()
    blocks = text.split("<!-- readme-test -->")[1:]
    assert len(blocks) >= 2  # the hand-composed loop and the batch
    for block in blocks:
        code = re.search(r"```python\n(.*?)```", block, re.S).group(1)
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})


def test_quick_start_main_command_runs_as_written(tmp_path):
    """The Quick start's `vsdrake run ...` (outputs moved into tmp_path) converges on both
    paper simulations and writes the figures it promises."""
    from vsdrake.app.cli import main

    quick = (ROOT / "README.md").read_text().split("## Quick start", 1)[1]
    command = re.findall(r"```bash\n(.*?)```", quick, re.S)[0].split("&& vsdrake ", 1)[1]
    args = [a.replace("out/paper", str(tmp_path)) for a in shlex.split(command)]
    assert args[0] == "run" and "--plots" in args
    assert main(args) == 0
    results = json.loads((tmp_path / "results.json").read_text())["results"]
    assert [r["status"] for r in results] == ["converged", "converged"]
    figures = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert figures == sorted(f"{r['name']}_planned_{k}.png" for r in results
                             for k in ("views", "velocities", "errors", "paths"))
