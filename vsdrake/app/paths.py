"""Where the ``vsdrake`` commands write, checked before any work starts.

* :func:`check_output_file` / :func:`check_output_dir`: an ``--out``-like option names a
  writable file (not a directory, not one of the command's input files) or a directory (not
  an existing file); refused with :class:`OutputPathError` (exit code 2) naming the option.
* :func:`task_output_path`: **the** function that turns a task name into a file path
  (``--save-logs``, ``--meshcat``); every per-task file the app writes goes through it, so a
  task name can never place a file outside the directory the user chose.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["OutputPathError", "check_output_file", "check_output_dir", "task_output_path"]


class OutputPathError(ValueError):
    """An output path that cannot be written as asked (the message names the option)."""


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except OSError:
        return False


def _writable_dir(directory: Path, option: str, path) -> None:
    if directory.exists() and not directory.is_dir():
        raise OutputPathError(f"{option} {path}: {directory} is a file, not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputPathError(f"{option} {path}: cannot create {directory}: {err}") from None
    if not os.access(directory, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option} {path}: cannot write into {directory}")


def check_output_file(
    path: str | os.PathLike, option: str = "--out", inputs: dict[str, object] | None = None
) -> Path:
    """``path`` as a :class:`Path` once it is known to be writable as a file.

    Parameters
    ----------
    path : the file the option names.
    option : the option's name as the user typed it, for the message.
    inputs : option name -> input path (or list of paths) of the same command; writing over
        one of them is refused.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"{option} {path}: is a directory; give a file name in it")
    for name, value in (inputs or {}).items():
        values = value if isinstance(value, list | tuple) else [value]
        for v in values:
            if v is not None and _same_file(p, Path(v)):
                raise OutputPathError(f"{option} {path}: is the {name} file; refusing to "
                                      "overwrite an input")
    _writable_dir(p.parent, option, path)
    return p


def check_output_dir(path: str | os.PathLike, option: str) -> Path:
    """``path`` as a :class:`Path` once it is (made) a writable directory."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{option} {path}: is a file; give a directory")
    _writable_dir(p, option, path)
    return p


def task_output_path(directory: str | os.PathLike, file_name: str) -> Path:
    """``directory / file_name`` for a per-task file whose name holds a task name; refused
    (``OutputPathError``) if it would not be a file directly inside ``directory``."""
    base = Path(directory)
    path = base / file_name
    if Path(file_name).name != file_name or file_name in ("", ".", ".."):
        raise OutputPathError(
            f"file name {file_name!r} (from a task name) is not a plain file name; it would "
            f"be written outside {base}"
        )
    return path
