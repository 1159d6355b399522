"""Plots of ``vsdrake report``: success rate per difficulty bin, one line per method."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

__all__ = ["plot_success", "edge_label"]


def edge_label(x: float) -> str:
    """A bin edge as text: ``"∞"`` for infinity, else ``f"{x:g}"``."""
    return "∞" if math.isinf(x) else f"{x:g}"


def plot_success(summary: dict, key: str, path: str | os.PathLike) -> Path:
    """Success rate per bin of ``key`` (``by_rotation_deg`` or ``by_distance_ratio``), one
    line per method on one figure, written to ``path`` (PNG/SVG/PDF by extension)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    labels = []
    for method, s in summary["methods"].items():
        bins = s[key]
        labels = [f"{edge_label(b['lo'])}–{edge_label(b['hi'])}" for b in bins]
        y = [np.nan if b["success_rate"] is None else 100.0 * b["success_rate"] for b in bins]
        ax.plot(range(len(bins)), y, marker="o", label=f"{method} ({s['tasks']} tasks)")
    ax.set_xticks(range(len(labels)), labels)
    ax.set_xlabel(
        "rotation angle between initial and desired view [deg]"
        if key == "by_rotation_deg"
        else "distance ratio (desired / initial)"
    )
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(-5.0, 105.0)
    ax.grid(True, alpha=0.3)
    ax.legend()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
