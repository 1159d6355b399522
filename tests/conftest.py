"""Test configuration: hypothesis runs derandomised (the same examples on every run, so CI
cannot flake on a newly drawn case) and keeps no example database in the work tree."""

from hypothesis import settings

settings.register_profile("vsdrake", derandomize=True, database=None, print_blob=True)
settings.load_profile("vsdrake")
