"""What the benchmark scripts (``scripts/bench_*.py``) share: planted wrong loops, the robust
benchmark's cells and its report.

- ``wrong_loops``: wrong loop closures added to a pose graph (``add_outliers``).
- ``robust_cells``: one solve per (graph, outliers, seed, option), scored and cached as JSON.
- ``robust_report``: the cached cells summarised into Markdown, JSON and plots.
"""
