"""Plots of ``vsdrake sweep``: success rate and final errors against the image noise."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from vsdrake.filenames import number_label
from vsdrake.plots.style import letter_panels, place_legend, save_figure

__all__ = ["sweep_figure", "plot_sweep"]


def _series_label(row: dict) -> str:
    label = row["method"]  # exact numbers: two grid values never merge into one line
    if row["focal_error"]:
        label += f", focal {number_label(100 * row['focal_error'])}%"
    if row["principal_point_error"]:
        label += f", pp {number_label(row['principal_point_error'])}"
    if row.get("distortion_error"):
        label += f", lens {number_label(100 * row['distortion_error'])}%"
    return label


def _y(rows, key, scale=1.0):
    return np.array([np.nan if r["summary"][key] is None else scale * r["summary"][key]
                     for r in rows])


def sweep_figure(rows: list[dict], *, noise_in_px: bool = True):
    """Three panels against the noise level, one line per method (and calibration error).

    Parameters
    ----------
    rows : list of dict
        The grid points of ``vsdrake sweep`` (``method``, ``noise``, ``focal_error``,
        ``principal_point_error``, ``summary``).
    noise_in_px : bool
        Whether ``noise`` is in pixels (else in K's image units); only the axis label.

    Returns
    -------
    matplotlib.figure.Figure
        (a) success rate [%]; (b) final position error relative to the distance [%] (median
        solid, 90th percentile dashed); (c) final rotation error [deg] (likewise).
    """
    from matplotlib.figure import Figure

    series: dict[str, list[dict]] = {}
    for row in rows:
        series.setdefault(_series_label(row), []).append(row)
    fig = Figure(figsize=(15.0, 4.2), layout="constrained")
    ax_s, ax_p, ax_r = fig.subplots(1, 3)
    for k, (label, rs) in enumerate(series.items()):
        rs = sorted(rs, key=lambda r: r["noise"])
        x = np.array([r["noise"] for r in rs])
        color = f"C{k}"
        ax_s.plot(x, _y(rs, "success_rate", 100.0), "o-", color=color, label=label)
        ax_p.plot(x, _y(rs, "position_rel_median", 100.0), "o-", color=color,
                  label=f"{label} median")
        ax_p.plot(x, _y(rs, "position_rel_p90", 100.0), "s--", color=color,
                  label=f"{label} 90th pct.")
        ax_r.plot(x, _y(rs, "rotation_deg_median"), "o-", color=color, label=f"{label} median")
        ax_r.plot(x, _y(rs, "rotation_deg_p90"), "s--", color=color, label=f"{label} 90th pct.")
    xlabel = "image noise std [px]" if noise_in_px else "image noise std [K's units]"
    ax_s.set_ylabel("converged [%]")
    ax_s.set_ylim(-5.0, 105.0)
    ax_p.set_ylabel("final position error [% of the distance]")
    ax_r.set_ylabel("final rotation error [deg]")
    for ax in (ax_p, ax_r):
        ax.set_yscale("log")
    for ax, title in ((ax_s, "success rate"), (ax_p, "position error"),
                      (ax_r, "rotation error")):
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.grid(True, alpha=0.3)
        place_legend(ax, fontsize=7)
    letter_panels(fig)
    return fig


def plot_sweep(rows: list[dict], path: str | os.PathLike, *, noise_in_px: bool = True) -> Path:
    """Write :func:`sweep_figure` to ``path`` (PNG, PDF or SVG by its suffix).

    Parameters
    ----------
    rows : list of dict
        See :func:`sweep_figure`.
    path : str or os.PathLike
        The file.
    noise_in_px : bool
        See :func:`sweep_figure`.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return save_figure(sweep_figure(rows, noise_in_px=noise_in_px), path)
