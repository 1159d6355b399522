"""Numpy-only math of vsdrake. Never imports pydrake (a test checks it)."""
