"""Solve a pose graph as the back end is configured: rejection stage, then batch or iSAM2.

The one entry point ``process``, ``optimize`` and the benchmarks share, so that a
``BackendConfig`` means the same wherever it is used.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from loopgraph.backend.config import STAGED, BackendConfig
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.backend.rejection import make_rejection
from loopgraph.backend.staged import solve_staged, solve_staged_incremental

__all__ = ["solve", "solve_incremental", "solve_robust"]


def solve(
    graph: PoseGraph, config: BackendConfig | None = None, keep: np.ndarray | None = None
) -> OptimizationResult:
    """Reject outlier loops (``config.rejection``), then solve with ``config.robust``.

    With ``config.solver == "mcl"`` the graph goes to Monte-Carlo localisation instead
    (``backend.mcl.localize``; no rejection stage, robust option unused).

    Parameters
    ----------
    graph : PoseGraph
    config : BackendConfig, optional
        Default ``BackendConfig()``.
    keep : ndarray, shape (L,), bool, optional
        The rejection stage's decision when already made on this graph (a benchmark running
        several solver options after one PCM); it is used as is and not timed.

    Returns
    -------
    OptimizationResult
        ``robust`` is ``config.label`` (``"pcm+gnc"``); ``seconds`` includes the rejection stage.
    """
    config = config if config is not None else BackendConfig()
    if config.solver == "mcl":
        from loopgraph.backend.mcl import localize

        return localize(graph, config)
    from loopgraph.backend.gtsam_adapter import optimize

    start = time.perf_counter()
    if keep is None and config.rejection != "none":
        keep = make_rejection(config.rejection, config.pcm_probability).reject(graph)
    rejection_seconds = time.perf_counter() - start
    if config.incremental:
        result, steps = solve_incremental(graph, config)
        result = dataclasses.replace(result, step_seconds=steps)
    elif config.robust == STAGED:
        result = solve_staged(
            graph,
            keep=keep,
            inlier_probability=config.inlier_probability,
            max_iterations=config.max_iterations,
            relative_error_tol=config.relative_error_tol,
        )
    else:
        result = optimize(
            graph,
            config.robust,
            max_iterations=config.max_iterations,
            relative_error_tol=config.relative_error_tol,
            inlier_probability=config.inlier_probability,
            kernel_k=config.kernel_k,
            dcs_phi=config.dcs_phi,
            keep=keep,
        )
    return dataclasses.replace(result, robust=config.label, seconds=result.seconds + rejection_seconds)


def solve_incremental(graph: PoseGraph, config: BackendConfig) -> tuple[OptimizationResult, np.ndarray]:
    """``config``'s incremental solve (``config.incremental``; no rejection stage), node by node.

    Returns the result and each node's update time [s], shape (N,).
    """
    from loopgraph.backend.gtsam_adapter import optimize_incremental

    isam = dict(
        relinearize_threshold=config.relinearize_threshold,
        relinearize_skip=config.relinearize_skip,
        final_updates=config.final_updates,
        inlier_probability=config.inlier_probability,
    )
    if config.robust == STAGED:
        return solve_staged_incremental(graph, **isam)
    return optimize_incremental(graph, config.robust, dcs_phi=config.dcs_phi, **isam)


def solve_robust(
    graph: PoseGraph, robust: str = STAGED, *, keep: np.ndarray | None = None, **options
) -> OptimizationResult:
    """``solve`` with ``BackendConfig(robust=robust, **options)``: a ``--robust`` spelling in one call.

    ``robust`` may be ``"pcm+NAME"``; ``options`` are other ``BackendConfig`` fields
    (``dcs_phi``, ``max_iterations`` ...).
    """
    return solve(graph, BackendConfig(robust=robust, **options), keep)
