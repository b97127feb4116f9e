"""The job kinds a sweep cell runs, each writing the run folder its single command writes.

- ``process``: ``loopgraph.process`` of the cell's run configuration (``metrics.json`` as
  ``loopgraph process`` writes it).
- ``detect``: ``loopgraph.detect`` of it.
- ``optimize``: a spoiled graph: a benchmark pose graph (``backend.graph_datasets``) or a
  pose-graph file, with wrong loops added by ``eval.benchmarking.wrong_loops.add_outliers``
  (kind, count, seed), solved by ``loopgraph.optimize``. Besides that command's figures the
  cell scores the solve as the robust benchmark does (``eval.benchmarking.robust_cells``): ATE
  [m] (``eval.metrics.ate_rmse``) against the ground truth, or against the outlier-free
  least-squares solve where the graph has none (cached in ``reference``), and the precision and
  recall of loop acceptance (``robust_cells.precision_recall``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["run_job", "benchmark_graph"]


def benchmark_graph(graph: dict[str, str]):
    """The ``BenchmarkGraph`` a cell's ``job["graph"]`` names (a Vertigo graph, one of the gtsam
    wheel's, or a file)."""
    from loopgraph.backend.graph_datasets import BenchmarkGraph, load_vertigo, load_wheel, read_pose_graph

    if "root" in graph:
        return load_vertigo(graph["name"], graph["root"])
    if "wheel" in graph:
        return load_wheel(graph["wheel"])
    return BenchmarkGraph(graph["name"], read_pose_graph(graph["path"]), None)


def _optimize(job: dict[str, Any], out: Path, reference: Path) -> dict[str, Any]:
    import numpy as np

    from loopgraph.backend.config import BackendConfig
    from loopgraph.eval.api import optimize
    from loopgraph.eval.benchmarking.robust_cells import clean_reference, precision_recall
    from loopgraph.eval.benchmarking.wrong_loops import add_outliers
    from loopgraph.eval.metrics import ate_rmse
    from loopgraph.frontend.config import config_from_mapping

    bench = benchmark_graph(job["graph"])
    outliers = job["outliers"]
    graph, is_outlier = add_outliers(bench.graph, outliers["count"], outliers["kind"], outliers["seed"])
    truth = bench.truth
    if truth is None:
        reference.mkdir(parents=True, exist_ok=True)
        clean_reference(bench, reference)
        truth = np.load(reference / f"{bench.name}_clean.npy")
    solved = optimize(graph, config=config_from_mapping(BackendConfig, job["backend"], "backend"), out=out)
    precision, recall = precision_recall(solved.result.loop_accepted, is_outlier)
    return {
        **solved.metrics,
        "outliers": outliers["count"],
        "ate": ate_rmse(solved.result.poses, truth),
        "ate_against": "truth" if bench.truth is not None else "clean solve",
        "precision": precision,
        "recall": recall,
    }


def run_job(kind: str, job: dict[str, Any], out: Path, reference: Path) -> dict[str, Any]:
    """Run one cell's job into the new folder ``out``; return its figures (``metrics.json``'s and more).

    Parameters
    ----------
    kind : str
        ``"process"``, ``"detect"`` or ``"optimize"``.
    job : dict
        ``Cell.job``.
    out : Path
        The run folder to write (must not exist yet; written atomically).
    reference : Path
        Cache of the outlier-free solves (``optimize`` on a graph without ground truth).
    """
    if kind == "optimize":
        return _optimize(job, out, reference)
    from loopgraph.eval.api import detect, process
    from loopgraph.eval.run_config import run_config_from_mapping

    config = run_config_from_mapping(job["config"])
    if kind == "process":
        return dict(process(config=config, out=out).metrics)
    if kind == "detect":
        return dict(detect(config=config, out=out).metrics)
    raise ValueError(f"unknown job kind {kind!r}")
