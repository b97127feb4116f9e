"""The robust benchmark's scoring: loop acceptance, the outlier-free reference, the cells' JSON files.

A cell of the benchmark is one ``optimize`` cell of a sweep (``eval.sweep.jobs``; run by
``scripts/bench_robust.py`` or ``loopgraph sweep scripts/sweeps/robust.toml``). Scores: ATE
(``eval.metrics.ate_rmse``, rigid alignment) against the ground truth, or against the
outlier-free least-squares solve where a graph has none (intel; ``clean_reference``); precision
and recall of loop acceptance (``precision_recall``); solve time [s].
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from loopgraph.backend.graph_datasets import BenchmarkGraph
from loopgraph.backend.gtsam_adapter import optimize
from loopgraph.eval.metrics import ate_rmse
from loopgraph.frontend.atomic import atomic_write, atomic_write_text

__all__ = ["precision_recall", "read_json", "write_json", "clean_reference"]


def precision_recall(accepted: np.ndarray, is_outlier: np.ndarray) -> tuple[float, float]:
    """Precision and recall of accepting the correct loops (precision 1 if none accepted).

    Parameters
    ----------
    accepted, is_outlier : ndarray, shape (L,), bool
        Per loop: accepted by the solve; planted (``add_outliers``'s mask).
    """
    tp = int(np.sum(accepted & ~is_outlier))
    n_acc, n_true = int(np.sum(accepted)), int(np.sum(~is_outlier))
    return (tp / n_acc if n_acc else 1.0), (tp / n_true if n_true else 1.0)


def read_json(path: Path) -> dict | None:
    """The JSON object cached at ``path``, None when there is none."""
    return json.loads(path.read_text()) if path.exists() else None


def write_json(path: Path, data: dict) -> None:
    """Cache ``data`` at ``path`` (atomically)."""
    atomic_write_text(path, json.dumps(data, indent=1) + "\n")


def clean_reference(bench: BenchmarkGraph, cells: Path) -> dict:
    """The outlier-free least-squares solve: its ATE and (without truth) its poses as reference.

    Cached as ``<name>_clean.json`` (``ate``, ``seconds``, ``has_truth``) and ``<name>_clean.npy``
    (the poses) in ``cells``.
    """
    path = cells / f"{bench.name}_clean.json"
    cached = read_json(path)
    if cached is not None and (cells / f"{bench.name}_clean.npy").exists():
        return cached
    result = optimize(bench.graph, "none")
    with atomic_write(cells / f"{bench.name}_clean.npy", "wb") as handle:
        np.save(handle, result.poses)
    truth = bench.truth if bench.truth is not None else result.poses
    info = {
        "ate": ate_rmse(result.poses, truth),
        "seconds": result.seconds,
        "has_truth": bench.truth is not None,
    }
    write_json(path, info)
    return info
