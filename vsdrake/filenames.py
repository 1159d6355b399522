"""Names that become file names (task names), and the one function that joins them to a directory.

A name is safe as one path component on every common file system: :data:`NAME_PATTERN`
(letters, digits, ``_``, ``-``, ``.``; not starting with ``.`` or ``-``). So it holds no
separator, is never ``.`` or ``..``, and is not taken for an option on a command line.

Lengths leave room for what the tool adds. A task name has at most :data:`NAME_MAX_LENGTH`
(128) characters (:func:`check_task_name`, when a suite is built); the file names made from
it add a method and a suffix (``<task>_classical_velocities.png``), so a name built from a
task name may have :data:`NAME_SUFFIX_ROOM` more characters (:func:`check_name`), and a whole
file name at most :data:`FILE_NAME_MAX_LENGTH` (the 255-byte limit of common file systems;
:func:`file_in`). A task name that loads can therefore always be written, with every suffix.
The task model (:mod:`vsdrake.tasks.model`) refuses other task names when a suite is built;
:func:`file_in` checks again when a writer builds a path, so no file the project writes lands
outside the directory it was given.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

__all__ = ["FIGURE_FORMATS", "FILE_NAME_MAX_LENGTH", "NAME_MAX_LENGTH", "NAME_PATTERN",
           "NAME_SUFFIX_ROOM", "check_name", "check_task_name", "file_in", "number_label"]

#: Longest task name.
NAME_MAX_LENGTH = 128
#: Characters a name built from a task name may add to it (``_classical`` is 10, a stem such
#: as ``<task>_classical_frames`` 17): :func:`check_name` allows ``NAME_MAX_LENGTH`` plus this.
NAME_SUFFIX_ROOM = 64
#: Longest file name (name and suffix): the 255-byte limit of ext4, APFS, NTFS (ASCII names).
FILE_NAME_MAX_LENGTH = 255
#: The figure file formats (``--figure-format``): raster PNG, vector PDF and SVG.
FIGURE_FORMATS = ("png", "pdf", "svg")
#: Allowed names (a regular expression matched against the whole name).
NAME_PATTERN = r"[A-Za-z0-9_][A-Za-z0-9_.\-]*"
_NAME = re.compile(NAME_PATTERN)
_SUFFIX = re.compile(r"[A-Za-z0-9_.\-]*")


def check_name(name: object, what: str = "name",
               max_length: int = NAME_MAX_LENGTH + NAME_SUFFIX_ROOM) -> str:
    """Return ``name`` if it is a safe file-name component, else raise ``ValueError``.

    Parameters
    ----------
    name : object
        The name (a task name, or one built from it such as ``<task>_planned``).
    what : str
        What it is, for the message.
    max_length : int
        Its longest allowed length (default: a task name plus :data:`NAME_SUFFIX_ROOM`).

    Returns
    -------
    str
        ``name``.

    Raises
    ------
    ValueError
        Saying what is allowed, e.g. ``name: '../x' is not allowed: use letters, digits, '_',
        '-', '.' (not starting with '.' or '-'), at most 128 characters``.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"{what}: must be a non-empty string, got {name!r}")
    if len(name) > max_length or not _NAME.fullmatch(name):
        shown = name if len(name) <= 60 else f"{name[:40]}... ({len(name)} characters)"
        raise ValueError(
            f"{what}: {shown!r} is not allowed: use letters, digits, '_', '-', '.' (not "
            f"starting with '.' or '-'), at most {max_length} characters"
        )
    return name


def check_task_name(name: object, what: str = "name") -> str:
    """:func:`check_name` with the task-name limit :data:`NAME_MAX_LENGTH`.

    Parameters
    ----------
    name : object
        The task name.
    what : str
        What it is, for the message.

    Returns
    -------
    str
        ``name``.
    """
    return check_name(name, what, NAME_MAX_LENGTH)


def file_in(directory: str | os.PathLike, name: str, suffix: str = "") -> Path:
    """``directory / (name + suffix)``, guaranteed to be a file directly inside ``directory``.

    Parameters
    ----------
    directory : str or os.PathLike
        The directory the file goes into (need not exist yet).
    name : str
        A name allowed by :func:`check_name` (e.g. a task name, or ``stem_taskname``).
    suffix : str
        Appended to the name, e.g. ``"_classical.npz"``; letters, digits, ``_ - .`` only.

    Returns
    -------
    Path
        The file's path.

    Raises
    ------
    ValueError
        If ``name`` is not allowed, ``suffix`` holds other characters (a separator, ...) or
        the file name is longer than :data:`FILE_NAME_MAX_LENGTH`.
    """
    check_name(name)
    if not _SUFFIX.fullmatch(suffix):
        raise ValueError(f"file suffix {suffix!r}: only letters, digits, '_', '-', '.' allowed")
    if len(name) + len(suffix) > FILE_NAME_MAX_LENGTH:
        raise ValueError(f"file name {name + suffix!r}: longer than {FILE_NAME_MAX_LENGTH} "
                         "characters")
    directory = Path(directory)
    path = directory / f"{name}{suffix}"
    if os.path.dirname(os.path.abspath(path)) != os.path.abspath(directory):  # belt and braces
        raise ValueError(f"{path}: not inside {directory}")
    return path


def number_label(x: float) -> str:
    """The shortest text that reads back as exactly ``x`` and is safe in a file name.

    ``f"{x:g}"`` when that is exact (``0``, ``0.5``, ``1e-05``), else ``repr(x)``
    (``0.1234561``, which ``:g`` prints as ``0.123456`` like ``0.1234562``); the ``+`` of an
    exponent is dropped (``1e300``) and ``-0.0`` is ``0``. Distinct floats get distinct labels.

    Parameters
    ----------
    x : float
        A finite number.

    Returns
    -------
    str
        Its label; ``float(label) == x``.
    """
    x = float(x) + 0.0  # -0.0 -> 0.0
    text = f"{x:g}"
    if float(text) != x:
        text = repr(x)
    return text.replace("+", "")
