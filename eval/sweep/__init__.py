"""``loopgraph sweep``: datasets x methods x parameter values x seeds, one cell per task on Dask.

A spec file (TOML) names the job kind and the axes in ``[sweep]``; every other table is the run
configuration all cells share (``eval.run_config``'s tables; for ``optimize``, ``[backend]`` and
``[outliers]``)::

    [sweep]
    kind = "process"              # process | detect | optimize (a spoiled graph)
    datasets = ["synthetic"]      # sources; or tables {name, source, "table.key" = value ...}
    methods = ["fs"]              # loop-closure methods (optimize: robust options)
    seeds = [3, 5]                # dataset seeds (optimize: the wrong loops' seeds); optional
    time_limit = 600              # seconds per cell (optional): then "timed out (> 600 s)"
    report = "robust"             # optional: also the robust or the loop benchmark's own tables
    [sweep.grid]                  # dotted run-configuration key -> values to sweep
    "backend.robust" = ["gnc", "cauchy"]
    [dataset]                     # shared by every cell
    frames = 200

Cells are the cartesian product datasets x methods x grid values (in the file's order) x
seeds. A dataset given as a table sets its own keys besides its source, e.g.
``{name = "lip6-angeli", source = "{data}/lip6_outdoor", "dataset.truth" = "angeli",
"detect.tolerance" = 10}``; ``{data}`` is the data root (``$LOOPGRAPH_DATA``), a relative path
starts at the spec's folder. ``"backend.robust"`` (and a method of an ``optimize`` sweep) is read
as ``--robust`` is: the spelling names the rejection and solver pair (``"pcm+gnc"``). An
``optimize`` dataset is a benchmark graph name (``backend.graph_datasets.BENCHMARK_GRAPHS``:
``manhattan``, ``ring``, ``ringCity``, ``intel`` under ``{data}/posegraphs``, ``manhattan-edges``
(Manhattan without its vertices), the gtsam wheel's ``sphere2500`` and ``city10000``) or a
pose-graph file; ``[outliers]`` ``kind`` (``random``, ``local``, ``grouped``) and ``count`` say
what wrong loops ``eval.benchmarking.wrong_loops`` adds (sweepable as ``"outliers.count"``).

iSAM2: an ``optimize`` cell with ``backend.incremental = true`` solves node by node (its methods
then ``backend.config.INCREMENTAL_OPTIONS``); its figures add ``step_median_ms``,
``step_max_ms`` and ``steps_seconds`` (the per-node updates). ``"backend.incremental" = [false,
true]`` in ``[sweep.grid]`` gives every solve its batch twin; ``report = "robust"`` then lists
each iSAM2 cell beside its twin (ATE, final error and position differences)::

    [sweep]
    kind = "optimize"
    datasets = ["city10000"]
    methods = ["staged"]
    seeds = [0]
    report = "robust"
    [sweep.grid]
    "outliers.count" = [0, 1000]
    "backend.incremental" = [false, true]

On Dask the cells run longest expected first (``runner.submission_order``: expected times from earlier
records of the same axes in the sweep folder).

Every cell's configuration is checked before anything runs: a bad key or value is one line
naming the spec file, the cell and the key. Pieces: ``spec`` (the file), ``cells`` (expansion
and identity), ``jobs`` (the three job kinds), ``execute`` (one cell: atomic folder, record,
time limit), ``runner`` (Dask or serial, resuming), ``report`` (``results.csv``, ``report.md``,
plots), ``benchmark_reports`` (the benchmarks' own tables).
"""

from loopgraph.eval.sweep.cells import Cell, code_version, expand_cells
from loopgraph.eval.sweep.runner import SweepResult, run_sweep
from loopgraph.eval.sweep.spec import SweepSpec, read_spec

__all__ = ["Cell", "SweepResult", "SweepSpec", "code_version", "expand_cells", "read_spec", "run_sweep"]
