"""Incremental solve of a pose graph with iSAM2 (``optimize_incremental``).

See the ``backend.gtsam_adapter`` docstring ("Incremental") for the update schedule.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import gtsam
import numpy as np
from scipy.stats import chi2

from loopgraph.backend.config import INCREMENTAL_KERNELS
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
    loop_entry: np.ndarray | None = None,
    revise: Callable[[OptimizationResult], np.ndarray | None] | None = None,
) -> tuple[OptimizationResult, np.ndarray]:
    """Solve a pose graph node by node with iSAM2.

    Parameters
    ----------
    graph : PoseGraph
        As for ``optimize``; every node k > 0 must have a constraint to an earlier node.
    robust : str
        One of ``INCREMENTAL_KERNELS``; the belief is used as in ``optimize``.
    relinearize_threshold : float
        iSAM2 relinearises a variable whose tangent update exceeds this [m, rad].
    relinearize_skip : int
        Check for relinearisation every this many updates.
    final_updates : int
        Extra iSAM2 updates without new factors after the last node.
    inlier_probability, dcs_phi : float
        As for ``optimize``.
    loop_entry : ndarray, shape (L,), int, optional
        Node after whose arrival each loop joins (at least its larger end; -1: not during the
        pass). Default: its larger end, every loop.
    revise : callable, optional
        After the pass and the final updates, called with the result so far; returns the loops
        to hold from then on as plain Gaussian factors (shape (L,) bool), or None to stop. Each
        answer is applied in one iSAM2 update (factors removed and added) plus ``final_updates``;
        the result is then measured again and ``revise`` asked again.

    Returns
    -------
    result : OptimizationResult
        As ``optimize`` would report it; ``iterations`` is the number of iSAM2 updates and
        ``seconds`` their total time.
    step_seconds : ndarray, shape (N,)
        Wall time of the update that added node k (with its estimate read back) [s].
    """
    if robust not in INCREMENTAL_KERNELS:
        raise ValueError(f"incremental robust option must be one of {INCREMENTAL_KERNELS}, got {robust!r}")
    check_arguments(graph, robust, 1, inlier_probability)
    width = kernel_width(graph.dim, inlier_probability)
    problem = build(graph, robust, width, dcs_phi)
    n_loops = len(problem.loop_index)
    ends = np.array([max(c.i, c.j) for c in graph.loops], dtype=int).reshape(n_loops)
    entry = ends if loop_entry is None else np.asarray(loop_entry, dtype=int).reshape(n_loops)
    if np.any((entry >= 0) & (entry < ends)) or np.any(entry >= len(graph)):
        raise ValueError("loop_entry must be -1 or a node between a loop's larger end and the last node")
    # Solve factors per node: each factor joins when its last node does, a loop at its entry.
    joins = np.array([max(problem.solve.at(k).keys()) for k in range(problem.solve.size())], dtype=int)
    joins[list(problem.solve_loop_index)] = entry[list(problem.kept)]
    by_node: list[list[int]] = [[] for _ in range(len(graph))]
    for k in np.flatnonzero(joins >= 0):
        by_node[joins[k]].append(int(k))
    isam = gtsam.ISAM2(_isam_params(relinearize_threshold, relinearize_skip))
    get = isam.calculateEstimatePose2 if graph.dim == 3 else isam.calculateEstimatePose3
    step_seconds, previous = np.zeros(len(graph)), graph.poses[0]
    slot: dict[int, int] = {}  # solve factor index -> its index inside iSAM2
    for n in range(len(graph)):
        factors, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        for k in by_node[n]:
            factors.add(problem.solve.at(k))
        # Odometry-style initial guess: the last estimate moved by the initial relative pose.
        guess = graph.poses[0] if n == 0 else previous @ relative(graph.poses[n - 1], graph.poses[n])
        values.insert(n, to_gtsam(guess))
        tick = time.perf_counter()
        update = isam.update(factors, values)
        previous = get(n).matrix()
        step_seconds[n] = time.perf_counter() - tick
        slot.update(zip(by_node[n], update.getNewFactorsIndices(), strict=True))
    tick = time.perf_counter()
    for _ in range(final_updates):
        isam.update()
    settings = (width, dcs_phi, float(chi2.ppf(inlier_probability, graph.dim)))
    updates = len(graph) + final_updates
    estimate = isam.calculateEstimate()
    result = make_result(graph, problem, robust, estimate, None, settings, updates, 0.0, robust)
    held: dict[int, int] = {problem.solve_loop_index[m]: position for m, position in enumerate(problem.kept)}
    held = {k: position for k, position in held.items() if k in slot}  # solve index -> loop position
    gaussian: dict[int, int] = {}  # loop position -> iSAM2 index of its plain Gaussian factor
    while revise is not None and (keep := revise(result)) is not None:
        remove = [slot[k] for k, position in held.items() if not (keep[position] and position in gaussian)]
        remove += [index for position, index in gaussian.items() if not keep[position]]
        gaussian = {position: index for position, index in gaussian.items() if keep[position]}
        held = {}
        factors = gtsam.NonlinearFactorGraph()
        added = [int(position) for position in np.flatnonzero(keep) if position not in gaussian]
        for position in added:
            factors.add(problem.reference.at(problem.loop_index[position]))
        update = isam.update(factors, gtsam.Values(), sorted(set(remove)))
        gaussian.update(zip(added, update.getNewFactorsIndices(), strict=True))
        for _ in range(final_updates):
            isam.update()
        updates += 1 + final_updates
        estimate = isam.calculateEstimate()
        result = make_result(graph, problem, "none", estimate, None, settings, updates, 0.0, robust)
        result = dataclasses.replace(result, loop_weights=keep.astype(float), loop_accepted=keep.copy())
    seconds = float(step_seconds.sum() + time.perf_counter() - tick)
    return dataclasses.replace(result, seconds=seconds), step_seconds
