"""Drake LeafSystems of vsdrake: thin wrappers over :mod:`vsdrake.math`."""
