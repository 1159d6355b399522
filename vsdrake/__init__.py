"""vsdrake: planned image-based visual servoing on Drake's systems framework.

See :mod:`vsdrake.conventions` for frames, units, velocity order and image coordinates.
"""

__version__ = "0.1.0"
