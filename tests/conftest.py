"""Test configuration and the session's shared simulations.

Hypothesis runs derandomised (the same examples on every run, so CI cannot flake on a newly
drawn case) and keeps no example database in the work tree.

The paper's two simulations are run once per session, not once per test file that needs
them: :func:`paper_runs` (the Drake closed loop from a distance guess of half the true
``d_i``, the plane law: what ``examples/paper_simulations.py`` and the closed-loop tests
check) and :func:`quick_start` (the README's Quick start ``vsdrake run ...``, as written).

The suite runs on two pytest-xdist workers (``-n 2 --dist loadgroup``: ``.ci/run``, the
README). :func:`pytest_collection_modifyitems` puts the tests that share a module- or
session-scoped fixture of ``tests/`` into one ``xdist_group``, so each such fixture is still
computed once per run, on one worker; every other test goes to whichever worker is free.

:func:`can_render` skips a test module where the VTK renderer cannot run: the modules that
render use it (``pytestmark = pytest.mark.usefixtures("can_render")``).
"""

from __future__ import annotations

import contextlib
import inspect
import os
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("vsdrake", derandomize=True, database=None, print_blob=True)
settings.load_profile("vsdrake")

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
PAPER_TASKS = ("paper_sim1", "paper_sim2")
#: The distance guess of :func:`paper_runs`, as a multiple of each task's true d_i.
PAPER_GUESS_FACTOR = 0.5


def _shared_fixture_keys(item) -> set[str]:
    """The module- and session-scoped fixtures of ``tests/`` that ``item`` uses, as keys: a
    module fixture by its test module (it is computed once per module), a session fixture by
    its name; and the item's own ``xdist_group`` names."""
    keys = {
        f"group:{m.args[0] if m.args else m.kwargs.get('name', 'default')}"
        for m in item.iter_markers("xdist_group")
    }
    info = getattr(item, "_fixtureinfo", None)
    for name in item.fixturenames if info is not None else ():
        defs = info.name2fixturedefs.get(name)
        if not defs:
            continue
        fixture = defs[-1]
        source = inspect.getsourcefile(fixture.func) or ""
        if not Path(source).resolve().is_relative_to(TESTS):
            continue  # pytest's own (tmp_path_factory, ...): cheap
        if fixture.scope == "module":
            keys.add(f"module:{item.nodeid.split('::', 1)[0]}")
        elif fixture.scope in ("package", "session"):
            keys.add(f"{fixture.scope}:{name}")
    return keys


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist: the tests sharing a fixture of :func:`_shared_fixture_keys`
    (directly or through a chain of them) get one ``xdist_group``, named after the smallest
    key of the chain (or its explicit group); tests with an explicit group keep it. Tests
    marked ``slow`` are handed out first (after the groups, which xdist hands out first), so
    that no worker is left with a long test at the end while the other one waits."""
    if "PYTEST_XDIST_WORKER" not in os.environ:
        return  # a serial run: nothing to group (the controller collects nothing)
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # stable
    parent: dict[str, str] = {}

    def find(key: str) -> str:
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    item_keys = [sorted(_shared_fixture_keys(item)) for item in items]
    for keys in item_keys:
        for other in keys[1:]:
            a, b = find(keys[0]), find(other)
            if a != b:
                parent[max(a, b)] = min(a, b)
    names: dict[str, str] = {}
    for keys in item_keys:
        for key in keys:
            root = find(key)
            if key.startswith("group:") and (root not in names or names[root] > key):
                names[root] = key  # an explicit group names its chain
    for item, keys in zip(items, item_keys, strict=True):
        if keys and not any(k.startswith("group:") for k in keys):
            root = find(keys[0])
            name = names.get(root, root).removeprefix("group:")
            item.add_marker(pytest.mark.xdist_group(name))


@pytest.fixture(scope="module")
def can_render():
    """Skip the module's tests where the rendered camera cannot run here (no VTK render
    context: :func:`~vsdrake.diagrams.rendered_camera.check_rendering`, with its reason)."""
    import vsdrake.diagrams.rendered_camera as rc

    try:
        rc.check_rendering()
    except rc.RenderUnavailableError as err:
        pytest.skip(str(err))


@dataclass(frozen=True)
class PaperRun:
    """One simulated paper task: the built loop, its record and its metrics."""

    loop: object
    record: object
    metrics: dict


@pytest.fixture(scope="session")
def paper_runs() -> dict[str, PaperRun]:
    """``{name: PaperRun}``: each paper task on the free-flying camera, planned IBVS with
    the default controller (plane law) from a guess of 0.5 times the true ``d_i``, default
    run options. Shared by every test that needs these runs (read them, do not change them).
    """
    from vsdrake.diagrams.servo_loops import build_planned_ibvs

    from vsdrake.control.servo import ControllerConfig
    from vsdrake.setup.planning import plan_scenario
    from vsdrake.sim.metrics import compute_metrics, plane_distance
    from vsdrake.sim.run_options import RunOptions
    from vsdrake.sim.simulate import simulate
    from vsdrake.tasks.builtin import builtin_suite
    from vsdrake.tasks.scenario import scenario_from_task

    suite = builtin_suite("paper")
    runs = {}
    for name in PAPER_TASKS:
        task = suite.task(name)
        d_i = plane_distance(task.X_OC_initial, suite.points_O)
        config = ControllerConfig(distance_guess_m=PAPER_GUESS_FACTOR * d_i)
        scenario = scenario_from_task(suite, task)
        plan, decomposition = plan_scenario(scenario, config)
        loop = build_planned_ibvs(scenario, plan, decomposition, config)
        record = simulate(loop, RunOptions())
        runs[name] = PaperRun(loop, record, compute_metrics(record).to_json())
    return runs


@dataclass(frozen=True)
class QuickStart:
    """The README's Quick start run: its arguments (outputs moved into a temporary folder),
    exit code, results and figure folder."""

    argv: list[str]
    code: int
    results: list[dict]
    figures: Path


def quick_start_command() -> list[str]:
    """The arguments of the README Quick start's ``vsdrake run ...`` (without ``vsdrake``)."""
    quick = (ROOT / "README.md").read_text(encoding="utf-8").split("## Quick start", 1)[1]
    block = re.findall(r"```bash\n(.*?)```", quick, re.S)[0]
    command = next(c.strip() for c in block.split("&&") if c.strip().startswith("vsdrake run"))
    return shlex.split(command)[1:]


@pytest.fixture(scope="session")
def quick_start(tmp_path_factory) -> QuickStart:
    """Run the Quick start command once per session, from the repository root (its task file
    path is relative), with its ``out/...`` paths moved into a temporary folder."""
    import json

    from vsdrake.app.cli import main

    tmp = tmp_path_factory.mktemp("quick_start")
    argv = [str(tmp / a) if a.startswith("out/") else a for a in quick_start_command()]
    with contextlib.chdir(ROOT):
        code = main(argv)
    out = Path(argv[argv.index("--out") + 1])
    results = json.loads(out.read_text())["results"] if out.exists() else []
    return QuickStart(argv, code, results, Path(argv[argv.index("--plots") + 1]))
