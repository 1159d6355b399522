"""The shipped built-in suites: ``paper``, ``roll``, ``canonical`` and ``arm``.

The shipped files ``vsdrake/data/tasks/{paper,roll,canonical,arm}.json`` are exactly what
:func:`generate_builtin` returns (a test checks it); regenerate them with
``python -m vsdrake.tasks.builtin`` after changing a generator. Load them with
:func:`builtin_suite`.
"""

from __future__ import annotations

from pathlib import Path

from vsdrake.tasks.arm_suite import arm_suite
from vsdrake.tasks.files import load_tasks, save_tasks
from vsdrake.tasks.model import TaskSuite
from vsdrake.tasks.suites import canonical_suite, paper_suite, roll_suite

__all__ = [
    "BUILTIN_SUITES",
    "TASKS_DATA_DIR",
    "builtin_suite",
    "generate_builtin",
    "write_builtin_files",
]

#: Names accepted by :func:`builtin_suite` (files in :data:`TASKS_DATA_DIR`).
BUILTIN_SUITES = ("paper", "roll", "canonical", "arm")
#: Directory of the shipped task files.
TASKS_DATA_DIR = Path(__file__).resolve().parent.parent / "data" / "tasks"


def builtin_suite(name: str) -> TaskSuite:
    """Load a shipped suite: ``paper``, ``roll``, ``canonical`` or ``arm``."""
    if name not in BUILTIN_SUITES:
        raise ValueError(f"unknown built-in suite {name!r}; choose from {BUILTIN_SUITES}")
    return load_tasks(TASKS_DATA_DIR / f"{name}.json")


_GENERATORS = {
    "paper": paper_suite,
    "roll": roll_suite,
    "canonical": canonical_suite,
    "arm": arm_suite,
}
assert tuple(_GENERATORS) == BUILTIN_SUITES


def generate_builtin(name: str) -> TaskSuite:
    """The suite that the shipped file ``{name}.json`` holds."""
    return _GENERATORS[name]()


def write_builtin_files(directory: str | Path = TASKS_DATA_DIR) -> list[Path]:
    """(Re)write the shipped task files; returns their paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    return [save_tasks(generate_builtin(n), directory / f"{n}.json") for n in BUILTIN_SUITES]


if __name__ == "__main__":
    for path in write_builtin_files():
        print(path)
