"""The documentation site builds with warnings as errors and documents every system and option.

The build needs the ``docs`` extra (Sphinx, furo, sphinx-argparse, myst-parser; the ``test``
extra pulls it in). Without it the build test skips, saying so, except in CI (``CI`` set),
where a missing extra is a failure.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import inspect
import json
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
DOCS_PACKAGES = ("sphinx", "furo", "sphinxarg", "myst_parser")

#: Options without help in the parser today. house-user is writing the option help (issue 16,
#: item 8): remove each entry once its help exists (the test fails on an entry that has help).
def _require_docs_toolchain():
    missing = [p for p in DOCS_PACKAGES if importlib.util.find_spec(p) is None]
    if missing:
        message = (
            f"the docs extra is not installed ({', '.join(missing)} missing): "
            "pip install -e '.[docs]'"
        )
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)


@pytest.mark.slow  # about a minute: started first on a pytest-xdist worker
def test_site_builds_with_warnings_as_errors(tmp_path):
    """``python -m sphinx -W -b html docs <out>``: the documented build command, fresh."""
    _require_docs_toolchain()
    out = tmp_path / "html"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "-E",
            "-q",
            "-b",
            "html",
            str(DOCS),
            str(out),
            "-d",
            str(tmp_path / "doctrees"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, f"sphinx failed:\n{run.stderr[-5000:]}"
    assert (out / "index.html").exists()
    # the systems' port diagrams and the generated tables are in the pages
    page = (out / "systems" / "AdaptiveIBVSController.html").read_text(encoding="utf-8")
    assert "pydrake-system" in page and "V_WC_C" in page
    formats = (out / "formats.html").read_text(encoding="utf-8")
    assert "dataclass-fields" in formats and "auxiliary_offset_C" in formats
    cli = (out / "cli.html").read_text(encoding="utf-8")
    assert "--distance-guess" in cli


def _leaf_systems() -> list[type]:
    from pydrake.systems.framework import LeafSystem

    found = {}
    for package in ("vsdrake", "vsdrake.diagrams"):
        pkg = importlib.import_module(package)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
            module = importlib.import_module(info.name)
            for obj in vars(module).values():
                if (
                    inspect.isclass(obj)
                    and issubclass(obj, LeafSystem)
                    and obj.__module__ == info.name
                    and not obj.__name__.startswith("_")  # a private base: its subclasses
                ):
                    found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return [found[k] for k in sorted(found)]


def _extension(name: str):
    """A module of docs/_ext, loaded from its file."""
    qualified = f"docs_ext_{name}"
    if qualified not in sys.modules:
        spec = importlib.util.spec_from_file_location(qualified, DOCS / "_ext" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[qualified] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return sys.modules[qualified]


def _block(doc: str) -> tuple[str, list[str], list[str]]:
    """name, input and output port names of the first ``pydrake_system`` block in ``doc``."""
    parse_system_block = _extension("pydrake_system").parse_system_block
    text = inspect.cleandoc(doc)
    body = text.split(".. pydrake_system::", 1)[1]
    lines = []
    for line in body.splitlines()[1:]:
        if line.strip() and not line.startswith("    "):
            break
        lines.append(line[4:])
    block = parse_system_block("\n".join(lines))
    return (block.name, [p.name for p in block.input_ports], [p.name for p in block.output_ports])


def test_every_leaf_system_has_a_port_block_and_a_page():
    """Every LeafSystem of the package: a ``pydrake_system`` block naming it, and a page under
    docs/systems/ that renders it with autoclass."""
    _require_docs_toolchain()
    systems = _leaf_systems()
    assert len(systems) >= 12  # the planner, controller, camera, kinematics, ...
    pages = {p.stem: p.read_text() for p in (DOCS / "systems").glob("*.rst")}
    problems = []
    for cls in systems:
        path = f"{cls.__module__}.{cls.__qualname__}"
        doc = cls.__doc__ or ""
        if ".. pydrake_system::" not in doc:
            problems.append(f"{path}: no pydrake_system block in its docstring")
            continue
        name, _, _ = _block(doc)
        if name != cls.__name__:
            problems.append(f"{path}: its pydrake_system block is named {name!r}")
        if f".. autoclass:: {path}" not in pages.get(cls.__name__, ""):
            problems.append(f"{path}: no docs/systems/{cls.__name__}.rst with its autoclass")
    assert not problems, problems


def test_every_system_page_renders_an_object_with_a_port_block():
    """The other way round: each page under docs/systems/ documents an existing object whose
    docstring has a ``pydrake_system`` block (the sub-diagram factories included)."""
    problems = []
    for page in sorted((DOCS / "systems").glob("*.rst")):
        match = re.search(r"^\.\. auto(?:class|function):: ([\w.]+)$", page.read_text(), re.M)
        if match is None:
            problems.append(f"{page.name}: no autoclass/autofunction")
            continue
        module, _, name = match[1].rpartition(".")
        obj = getattr(importlib.import_module(module), name, None)
        if obj is None or ".. pydrake_system::" not in (obj.__doc__ or ""):
            problems.append(f"{page.name}: {match[1]} missing or without a port block")
        if page.stem not in (DOCS / "systems" / "index.md").read_text():
            problems.append(f"{page.name}: not in the toctree of docs/systems/index.md")
    assert not problems, problems


_DECLARED = re.compile(r"Declare(?:Vector|Abstract)(Input|Output)Port\(\s*\"(\w+)\"")
_DECLARED_ANY = re.compile(r"Declare(?:Vector|Abstract|State)(?:Input|Output)Port\(")


def test_port_blocks_name_the_ports_the_systems_declare():
    """The ports of each block are the ports the class declares (where the source names them
    with string literals; a class that computes its port names is skipped)."""
    _require_docs_toolchain()
    problems, checked = [], 0
    for cls in _leaf_systems():
        source = "".join(  # the class and its package bases (ports declared in a base)
            inspect.getsource(c) for c in cls.__mro__ if c.__module__.startswith("vsdrake")
        )
        declared = {"Input": set(), "Output": set()}
        for kind, name in _DECLARED.findall(source):
            declared[kind].add(name)
        state_outputs = re.findall(r"DeclareStateOutputPort\(\s*\"(\w+)\"", source)
        declared["Output"] |= set(state_outputs)
        if len(_DECLARED_ANY.findall(source)) != sum(map(len, declared.values())):
            continue  # some port names are computed
        _, inputs, outputs = _block(cls.__doc__)
        checked += 1
        if set(inputs) != declared["Input"] or set(outputs) != declared["Output"]:
            problems.append(
                f"{cls.__name__}: block {sorted(inputs)} -> {sorted(outputs)}, "
                f"declared {sorted(declared['Input'])} -> "
                f"{sorted(declared['Output'])}"
            )
    assert checked >= 8
    assert not problems, problems


def _options(parser: argparse.ArgumentParser, path: str):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield f"{path} {name}", helps.get(name)
                yield from _options(sub, f"{path} {name}")
        elif not isinstance(action, argparse._HelpAction):
            name = "/".join(action.option_strings) or action.dest
            yield f"{path} {name}", action.help


def test_every_subcommand_and_option_has_help():
    """The CLI reference shows each option's help: none may be empty."""
    from vsdrake.app.cli import build_parser

    without = {
        name
        for name, help_text in _options(build_parser(), "vsdrake")
        if not (help_text or "").strip()
    }
    assert without == set(), "options without help"


def test_the_documented_task_file_example_loads(tmp_path):
    """The task file of docs/formats.rst is a valid task file."""
    from vsdrake.tasks import load_tasks

    text = (DOCS / "formats.rst").read_text()
    block = text.split(".. code-block:: json", 1)[1].split("\n\n")[1]
    example = tmp_path / "example.json"
    example.write_text(json.dumps(json.loads(block)))
    suite = load_tasks(example)
    assert [t.name for t in suite.tasks] == ["approach"]


def test_build_output_is_ignored_by_git():
    assert "docs/_build/" in (ROOT / ".gitignore").read_text().splitlines()
