"""Incremental solve of a pose graph with iSAM2 (``optimize_incremental``).

See the ``backend.gtsam_adapter`` docstring ("Incremental") for the update schedule.
"""

from __future__ import annotations

import time

import gtsam
import numpy as np
from scipy.stats import chi2

from loopgraph.backend.config import INCREMENTAL_OPTIONS
from loopgraph.backend.gtsam_adapter.batch import check_arguments, make_result
from loopgraph.backend.gtsam_adapter.factors import build, kernel_width, to_gtsam
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.frontend.geometry import relative


def _isam_params(relinearize_threshold: float, relinearize_skip: int) -> gtsam.ISAM2Params:
    params = gtsam.ISAM2Params()
    params.setOptimizationParams(gtsam.ISAM2GaussNewtonParams())
    params.setRelinearizeThreshold(relinearize_threshold)
    params.relinearizeSkip = relinearize_skip
    return params


def optimize_incremental(
    graph: PoseGraph,
    robust: str = "none",
    *,
    relinearize_threshold: float = 0.01,
    relinearize_skip: int = 1,
    final_updates: int = 5,
    inlier_probability: float = 0.99,
    dcs_phi: float = 1.0,
) -> tuple[OptimizationResult, np.ndarray]:
    """Solve a pose graph node by node with iSAM2.

    Parameters
    ----------
    graph : PoseGraph
        As for ``optimize``; every node k > 0 must have a constraint to an earlier node.
    robust : str
        One of ``INCREMENTAL_OPTIONS``; the belief is used as in ``optimize``.
    relinearize_threshold : float
        iSAM2 relinearises a variable whose tangent update exceeds this [m, rad].
    relinearize_skip : int
        Check for relinearisation every this many updates.
    final_updates : int
        Extra iSAM2 updates without new factors after the last node.
    inlier_probability, dcs_phi : float
        As for ``optimize``.

    Returns
    -------
    result : OptimizationResult
        As ``optimize`` would report it; ``iterations`` is the number of iSAM2 updates and
        ``seconds`` their total time.
    step_seconds : ndarray, shape (N,)
        Wall time of the update that added node k (with its estimate read back) [s].
    """
    if robust not in INCREMENTAL_OPTIONS:
        raise ValueError(f"incremental robust option must be one of {INCREMENTAL_OPTIONS}, got {robust!r}")
    check_arguments(graph, robust, 1, inlier_probability)
    width = kernel_width(graph.dim, inlier_probability)
    problem = build(graph, robust, width, dcs_phi)
    # Solve factors per node: each factor joins when its last node does.
    by_node: list[list[int]] = [[] for _ in range(len(graph))]
    for k in range(problem.solve.size()):
        by_node[max(problem.solve.at(k).keys())].append(k)
    isam = gtsam.ISAM2(_isam_params(relinearize_threshold, relinearize_skip))
    get = isam.calculateEstimatePose2 if graph.dim == 3 else isam.calculateEstimatePose3
    step_seconds, previous = np.zeros(len(graph)), graph.poses[0]
    for n in range(len(graph)):
        factors, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        for k in by_node[n]:
            factors.add(problem.solve.at(k))
        # Odometry-style initial guess: the last estimate moved by the initial relative pose.
        guess = graph.poses[0] if n == 0 else previous @ relative(graph.poses[n - 1], graph.poses[n])
        values.insert(n, to_gtsam(guess))
        tick = time.perf_counter()
        isam.update(factors, values)
        previous = get(n).matrix()
        step_seconds[n] = time.perf_counter() - tick
    tick = time.perf_counter()
    for _ in range(final_updates):
        isam.update()
    estimate = isam.calculateEstimate()
    seconds = float(step_seconds.sum() + time.perf_counter() - tick)
    settings = (width, dcs_phi, float(chi2.ppf(inlier_probability, graph.dim)))
    updates = len(graph) + final_updates
    result = make_result(graph, problem, robust, estimate, None, settings, updates, seconds, robust)
    return result, step_seconds
