"""Parameter sweeps (``stereotrack sweep SPEC.toml``): many runs of the scenario runner, one
output folder each, in parallel on a local process pool or a Dask cluster, resumable, with a
report. :mod:`.spec` reads the spec, :mod:`.executors` runs the work, :mod:`.run` sequences it,
:mod:`.report` writes report.md and its plots."""
