"""The ``vsdrake`` command: cli, runner (one task), batch (many tasks: processes or Dask),
report, bench."""
