"""The rules every vsdrake figure follows, in one place.

* **Panel letters**: :func:`letter_panels` prefixes the titles of a figure's panels with
  ``(a)``, ``(b)``, ... in the order they were added (left to right, then top to bottom).
  Every figure with more than one panel is lettered, from ``(a)`` in each file; a single
  panel has no letter.
* **Legends off the data**: :func:`place_legend` puts a legend outside its axes, to the right
  and top-aligned (below the axes for 3D ones), never over the curves. Constrained layout
  makes room for it.
* **File formats**: :func:`save_figure` writes ``<stem>.<format>`` with ``format`` one of
  :data:`FIGURE_FORMATS` (``--figure-format`` of ``vsdrake run --plots``, ``plan --figures``,
  ``report`` and ``sweep``); PNGs at :data:`DPI`.
"""

from __future__ import annotations

import os
import string
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vsdrake.filenames import FIGURE_FORMATS, file_in

__all__ = [
    "DPI",
    "FIGURE_FORMATS",
    "check_figure_format",
    "figure_file",
    "letter_panels",
    "panel_letter",
    "place_legend",
    "save_figure",
]

#: Raster resolution of PNG figures [dots per inch].
DPI = 110


def check_figure_format(figure_format: str) -> str:
    """``figure_format`` if it is one of :data:`FIGURE_FORMATS`.

    Parameters
    ----------
    figure_format : str
        A format name, e.g. ``"pdf"``.

    Returns
    -------
    str
        The same name.

    Raises
    ------
    ValueError
        If it is not one of :data:`FIGURE_FORMATS` (the message names ``--figure-format``).
    """
    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"--figure-format: {figure_format!r} is not one of "
                         f"{', '.join(FIGURE_FORMATS)}")
    return figure_format


def panel_letter(index: int) -> str:
    """The label of panel ``index`` (0-based): ``(a)``, ``(b)``, ..., ``(z)``, ``(aa)``, ...

    Parameters
    ----------
    index : int
        Panel number, from 0.

    Returns
    -------
    str
        The letter in parentheses.
    """
    letters = string.ascii_lowercase
    text = letters[index % 26]
    while index >= 26:
        index = index // 26 - 1
        text = letters[index % 26] + text
    return f"({text})"


def letter_panels(fig: Figure) -> None:
    """Prefix the title of each panel of ``fig`` with its :func:`panel_letter`.

    Panels are the figure's axes in the order they were added; colour bars and other axes
    without a title keep none but still count. A figure with one panel is left as it is.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; changed in place.

    Raises
    ------
    ValueError
        If a panel is lettered already (lettering twice would give ``(a) (a) ...``).
    """
    axes = fig.axes
    if len(axes) < 2:
        return
    for k, ax in enumerate(axes):
        title = ax.get_title()
        if title.startswith("(") and ") " in title[:6]:
            raise ValueError(f"panel {k} is lettered already: {title!r}")
        ax.set_title(f"{panel_letter(k)} {title}".rstrip())


def place_legend(ax, **kw):
    """The legend of ``ax`` outside the axes: right of it, top-aligned (3D axes: below it).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes whose labelled artists the legend lists.
    **kw
        Passed to ``ax.legend`` (e.g. ``fontsize``); the placement keys are set here.

    Returns
    -------
    matplotlib.legend.Legend or None
        The legend; None when nothing in ``ax`` has a label.
    """
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    kw.setdefault("fontsize", "small")
    if getattr(ax, "name", "") == "3d":
        kw.setdefault("ncol", 3)
        return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), **kw)
    kw.setdefault("ncol", 1 if len(handles) <= 9 else 2)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Write ``fig`` to ``path`` (the format from its suffix, one of :data:`FIGURE_FORMATS`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (no ``pyplot``: drawn by the Agg canvas).
    path : str or os.PathLike
        The file; its folder is created.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    check_figure_format(path.suffix.lstrip("."))
    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def figure_file(directory: str | os.PathLike, stem: str, suffix: str,
                figure_format: str = "png") -> Path:
    """``directory / (stem + suffix + "." + figure_format)``, ``stem`` checked as a file name.

    Parameters
    ----------
    directory : str or os.PathLike
        The folder of the figures.
    stem : str
        The name the file starts with (a task name, say); see :func:`vsdrake.filenames.file_in`.
    suffix : str
        What follows the stem, e.g. ``"_views"``.
    figure_format : str
        One of :data:`FIGURE_FORMATS`.

    Returns
    -------
    pathlib.Path
        The file path.
    """
    return file_in(directory, stem, f"{suffix}.{check_figure_format(figure_format)}")
