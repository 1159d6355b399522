"""Ready-made Drake diagrams of vsdrake (closed loops and camera plants)."""
