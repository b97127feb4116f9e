"""What the benchmark scripts (``scripts/bench_*.py``) share: planted wrong loops, the robust
benchmark's cells and its report.

- ``wrong_loops``: wrong loop closures added to a pose graph (``add_outliers``).
- ``robust_cells``: the robust benchmark's scores (loop acceptance, the outlier-free reference).
- ``robust_report``: its cells (written by ``eval.sweep.benchmark_reports``) summarised into
  Markdown, JSON and plots.
- ``loop_report``: the loop-detection benchmark's table.
"""
