"""Plots (matplotlib, Agg canvas): 2D figures like the paper's, 3D camera paths, the figure sets
of ``vsdrake run --plots`` and ``vsdrake plan --figures``, and the report plots."""
