"""Solve a :class:`~backend.pose_graph.PoseGraph` with GTSAM; the only module that imports gtsam.

The plain graph becomes a ``NonlinearFactorGraph`` (``BetweenFactorPose2/3`` per odometry and
loop constraint, ``PriorFactorPose2/3`` per prior, Gaussian noise from each information matrix)
plus ``Values`` at ``PoseGraph.poses``; the solution comes back as numpy ``(N, 3, 3)`` /
``(N, 4, 4)``. A graph without a prior is anchored by a tight prior (sigma ``ANCHOR_SIGMA``) on
node 0 at its initial pose.

Robust options (``ROBUST_OPTIONS``)
-----------------------------------
``"none"``
    Batch Levenberg--Marquardt, every loop kept (weight 1, accepted).
``"huber"``, ``"cauchy"``
    Loop factors wrapped in ``noiseModel.Robust`` with that m-estimator; odometry and priors stay
    Gaussian; Levenberg--Marquardt. The kernel width ``k`` is in Mahalanobis units (the norm of
    the whitened error of the whole factor) and defaults to ``sqrt(chi2.ppf(p, d))`` with
    ``p = inlier_probability`` (0.99) and ``d`` the factor dimension: 3.37 for SE(2), 4.10 for
    SE(3). The textbook constants (Huber 1.345, Cauchy 1.0) are for a *scalar* residual; our
    residual is the norm of a d-vector, whose inlier distribution is chi with d degrees of
    freedom (mean about sqrt(d)), so Cauchy 1.0 would give 80 % of correct SE(2) loops a weight
    below 0.5. With the chi-square width, a correct loop is fitted by plain least squares
    (Huber) or keeps weight >= 0.5 (Cauchy: ``w = 1 / (1 + (r/k)^2)``) with probability ``p``.
    ``loop_weights`` are ``mEstimator.weight(r)`` at the solution, ``r`` the whitened error
    norm of the (belief-scaled) loop factor; accepted means weight >= 0.5.
``"gnc"``, ``"gnc-gm"``
    ``gtsam.GncLMOptimizer`` with the truncated-least-squares or Geman--McClure loss; odometry
    and prior factors (the anchor included) are known inliers. GNC's inlier threshold is a cost
    threshold on the factor error ``0.5 * r^2``: ``setInlierCostThresholdsAtProbability(p)``
    sets ``0.5 * chi2.ppf(p, d)`` per factor (measured in gtsam 4.3: 5.672 for d = 3 and
    8.406 for d = 6 at p = 0.99, which is also gtsam's default). ``loop_weights`` are
    ``getWeights()`` (computed at GNC's last iterate); accepted means weight > 0.5. TLS weights
    end binary. Geman--McClure's end at ``(c / (c + 0.5 r^2))^2`` for threshold ``c``, so
    weight > 0.5 is a stricter gate, ``0.5 r^2 < 0.414 c``: r < 2.17 for SE(2), 2.64 for SE(3).

Belief
------
A constraint's ``belief`` (prior probability that a loop is correct) scales the information of
loop factors for ``"none"``, ``"huber"`` and ``"cauchy"`` (``information * max(belief,
MIN_BELIEF)``: a loop believed half as much counts half as much; the floor keeps the noise model
positive definite). GNC ignores it: GNC decides inlier or outlier from the residuals alone, and
scaling the information would *raise* the chance that a doubtful loop passes the chi-square
gate. Odometry and prior beliefs are not used.

Errors and residuals
--------------------
``initial_error``, ``final_error`` and ``loop_residuals`` are measured on the *reference*
Gaussian graph: every constraint at its stated information, no robust kernel, no belief
scaling, the anchor prior included. So the numbers are comparable between robust options;
``loop_residuals`` are ``sqrt(2 * error)`` of each un-robustified loop factor, the Mahalanobis
norm to compare with a chi-square gate.

GNC stopping
------------
GNC's relative cost tolerance is ``GNC_COST_TOL`` (1e-8) instead of gtsam's 1e-5, which was
measured to stop GNC-TLS after 3 iterations with every loop weight near 0 (all loops rejected)
when every loop starts far from consistent. GNC's own iteration limit stays at gtsam's 100.

Iterations
----------
Levenberg--Marquardt iterations for ``"none"``, ``"huber"`` and ``"cauchy"``; for GNC the outer
GNC iterations (each a full LM solve; 0 when GNC stops at once because every loop already fits),
which gtsam 4.3 reports only in its verbose summary: it is read from file descriptor 1 during
the solve (so other output of the process in that window is swallowed), and is -1 if fd 1
cannot be redirected. A robust option on a graph without loops is a plain LM solve.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass

import gtsam
import networkx as nx
import numpy as np
from scipy.stats import chi2

from backend.pose_graph import Constraint, OptimizationResult, PoseGraph
from frontend.geometry import se2_params

__all__ = ["ROBUST_OPTIONS", "ANCHOR_SIGMA", "MIN_BELIEF", "GNC_COST_TOL", "kernel_width", "optimize"]

ROBUST_OPTIONS = ("none", "huber", "cauchy", "gnc", "gnc-gm")

ANCHOR_SIGMA = 1e-6
"""Standard deviation [m, rad] per tangent component of the prior that anchors node 0."""

MIN_BELIEF = 1e-6
"""Floor of the belief that scales a loop's information, keeping the noise model invertible."""

GNC_COST_TOL = 1e-8
"""GNC's relative cost tolerance between outer iterations (see "GNC stopping" above): with a tiny
control parameter the weighted cost barely changes between iterations, which gtsam's 1e-5 takes
for convergence."""

_GNC_LOSS = {"gnc": gtsam.GncLossType.TLS, "gnc-gm": gtsam.GncLossType.GM}
_GNC_ITERATIONS = re.compile(rb"final iterations:\s*(\d+)")
_GNC_EARLY_STOP = b"maximum residual at initialization is small"


@dataclass(frozen=True)
class _Problem:
    """The gtsam side of a pose graph.

    ``solve`` is what the optimiser sees (robust kernels, belief scaling); ``reference`` is the
    plain Gaussian graph used for errors and residuals. Factor ``k`` is the same constraint in
    both; ``loop_index`` lists the factor indices of the loops in ``PoseGraph.loops`` order and
    ``inlier_index`` those of the odometry and prior factors.
    """

    solve: gtsam.NonlinearFactorGraph
    reference: gtsam.NonlinearFactorGraph
    initial: gtsam.Values
    loop_index: tuple[int, ...]
    inlier_index: tuple[int, ...]
    loop_scale: tuple[float, ...]


def kernel_width(dim: int, inlier_probability: float = 0.99) -> float:
    """Default Huber / Cauchy width ``k`` in Mahalanobis units: ``sqrt(chi2.ppf(p, dim))``."""
    return float(np.sqrt(chi2.ppf(inlier_probability, dim)))


def _to_gtsam(T: np.ndarray):
    """gtsam Pose2 / Pose3 from a (3, 3) / (4, 4) matrix."""
    if T.shape == (3, 3):
        x, y, theta = se2_params(T)
        return gtsam.Pose2(float(x), float(y), float(theta))
    # ClosestTo re-orthonormalises: Rot3 stores the matrix as given.
    return gtsam.Pose3(gtsam.Rot3.ClosestTo(T[:3, :3]), np.asarray(T[:3, 3], dtype=np.float64))


def _check_information(c: Constraint) -> None:
    info = c.information
    if not np.allclose(info, info.T, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(info).max()))):
        raise ValueError(f"constraint {c.i}-{c.j} ({c.kind}): information matrix is not symmetric")
    try:
        np.linalg.cholesky(info)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"constraint {c.i}-{c.j} ({c.kind}): information matrix is not positive definite"
        ) from None


def _factor(c: Constraint, noise):
    """Between or prior factor of a constraint with the given noise model."""
    measured = _to_gtsam(c.T_i_j)
    if c.kind == "prior":
        cls = gtsam.PriorFactorPose2 if c.dim == 3 else gtsam.PriorFactorPose3
        return cls(c.i, measured, noise)
    cls = gtsam.BetweenFactorPose2 if c.dim == 3 else gtsam.BetweenFactorPose3
    return cls(c.i, c.j, measured, noise)


def _check_anchored(graph: PoseGraph, anchors: set[int]) -> None:
    """Every node must be linked by constraints to an anchored node, else LM is singular."""
    links = nx.Graph()
    links.add_nodes_from(range(len(graph)))
    links.add_edges_from((c.i, c.j) for c in graph.constraints if c.kind != "prior")
    free = sorted(n for comp in nx.connected_components(links) if not comp & anchors for n in comp)
    if free:
        shown = ", ".join(map(str, free[:10])) + (" ..." if len(free) > 10 else "")
        raise ValueError(f"pose graph nodes not connected to any prior or to node 0: {shown}")


def _anchor(graph: PoseGraph) -> list[Constraint]:
    """The tight prior on node 0 when the graph has none."""
    if any(c.kind == "prior" for c in graph.constraints):
        return []
    info = np.eye(graph.dim) / ANCHOR_SIGMA**2
    return [Constraint(0, 0, graph.poses[0], info, "prior", "anchor", 1.0)]


def _build(graph: PoseGraph, robust: str, width: float) -> _Problem:
    """Factor graphs and initial values for a robust option."""
    constraints = list(graph.constraints) + _anchor(graph)
    _check_anchored(graph, {c.i for c in constraints if c.kind == "prior"})
    solve, reference = gtsam.NonlinearFactorGraph(), gtsam.NonlinearFactorGraph()
    loop_index, inlier_index, loop_scale = [], [], []
    for k, c in enumerate(constraints):
        _check_information(c)
        gaussian = gtsam.noiseModel.Gaussian.Information(c.information)
        reference.add(_factor(c, gaussian))
        if c.kind != "loop":
            inlier_index.append(k)
            solve.add(_factor(c, gaussian))
            continue
        loop_index.append(k)
        scale = 1.0 if robust.startswith("gnc") else max(c.belief, MIN_BELIEF)
        loop_scale.append(scale)
        noise = gaussian if scale == 1.0 else gtsam.noiseModel.Gaussian.Information(scale * c.information)
        if robust in ("huber", "cauchy"):
            noise = gtsam.noiseModel.Robust.Create(_estimator(robust, width), noise)
        solve.add(_factor(c, noise))
    initial = gtsam.Values()
    for n, T in enumerate(graph.poses):
        initial.insert(n, _to_gtsam(T))
    return _Problem(solve, reference, initial, tuple(loop_index), tuple(inlier_index), tuple(loop_scale))


def _estimator(robust: str, width: float):
    if robust == "huber":
        return gtsam.noiseModel.mEstimator.Huber.Create(width)
    return gtsam.noiseModel.mEstimator.Cauchy.Create(width)


def _lm_params(max_iterations: int, relative_error_tol: float) -> gtsam.LevenbergMarquardtParams:
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(relative_error_tol)
    return params


@contextlib.contextmanager
def _captured_stdout() -> Iterator[list[bytes]]:
    """Collect what C++ code writes to file descriptor 1 while the block runs.

    Yields a list that holds the captured bytes once the block ends; stays empty if fd 1 cannot
    be redirected (then the output goes where it would have gone).
    """
    out: list[bytes] = []
    try:
        sys.stdout.flush()  # keep Python's pending output out of the capture
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):
        saved = None
    if saved is None:
        yield out
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        try:
            yield out
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            sink.seek(0)
            out.append(sink.read())


def _solve_lm(problem: _Problem, lm: gtsam.LevenbergMarquardtParams) -> tuple[gtsam.Values, int]:
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.solve, problem.initial, lm)
    values = optimizer.optimize()
    return values, int(optimizer.iterations())


def _solve_gnc(
    problem: _Problem, robust: str, lm: gtsam.LevenbergMarquardtParams, inlier_probability: float
) -> tuple[gtsam.Values, int, np.ndarray]:
    """GNC solve; returns the values, the GNC iterations and the weight of every factor."""
    params = gtsam.GncLMParams(lm)
    params.setLossType(_GNC_LOSS[robust])
    params.setKnownInliers(list(problem.inlier_index))
    params.setRelativeCostTol(GNC_COST_TOL)
    params.setVerbosityGNC(gtsam.GncLMParams.Verbosity.SUMMARY)  # the only way to learn the iterations
    optimizer = gtsam.GncLMOptimizer(problem.solve, problem.initial, params)
    optimizer.setInlierCostThresholdsAtProbability(inlier_probability)
    with _captured_stdout() as captured:
        values = optimizer.optimize()
    return values, _gnc_iterations(b"".join(captured)), np.asarray(optimizer.getWeights(), dtype=np.float64)


def _gnc_iterations(summary: bytes) -> int:
    """GNC outer iterations from gtsam's verbose summary; 0 if it stopped at initialisation."""
    found = _GNC_ITERATIONS.search(summary)
    if found:
        return int(found.group(1))
    return 0 if _GNC_EARLY_STOP in summary else -1


def _poses(values: gtsam.Values, n: int, dim: int) -> np.ndarray:
    get = values.atPose2 if dim == 3 else values.atPose3
    return np.stack([get(k).matrix() for k in range(n)])


def _check_arguments(graph: PoseGraph, robust: str, max_iterations: int, inlier_probability: float) -> None:
    if robust not in ROBUST_OPTIONS:
        raise ValueError(f"unknown robust option {robust!r}; choose one of {', '.join(ROBUST_OPTIONS)}")
    if len(graph) == 0:
        raise ValueError("cannot optimise a pose graph with zero nodes")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
    if not 0.0 < inlier_probability < 1.0:
        raise ValueError(f"inlier_probability must be in (0, 1), got {inlier_probability}")


def optimize(
    graph: PoseGraph,
    robust: str = "gnc",
    *,
    max_iterations: int = 100,
    relative_error_tol: float = 1e-6,
    inlier_probability: float = 0.99,
    kernel_k: float | None = None,
) -> OptimizationResult:
    """Optimise a pose graph, optionally robust to wrong loop closures.

    Parameters
    ----------
    graph : PoseGraph
        Initial poses ``(N, 3, 3)`` or ``(N, 4, 4)`` and constraints; N >= 1.
    robust : str
        One of ``ROBUST_OPTIONS`` (see the module docstring).
    max_iterations : int
        Levenberg--Marquardt iteration limit (per LM solve inside GNC).
    relative_error_tol : float
        LM stops when the relative decrease of the error falls below this.
    inlier_probability : float
        Chi-square probability that sets the GNC inlier thresholds and the default Huber /
        Cauchy width.
    kernel_k : float, optional
        Huber / Cauchy width in Mahalanobis units; default ``kernel_width(dim, inlier_probability)``.

    Returns
    -------
    OptimizationResult
        Poses in the input's shape; per-loop weights, flags and Mahalanobis residuals in
        ``graph.loops`` order; errors of the reference Gaussian graph.

    Raises
    ------
    ValueError
        Unknown ``robust``, an empty graph, nodes not linked to an anchor, or an information
        matrix that is not symmetric positive definite.
    """
    _check_arguments(graph, robust, max_iterations, inlier_probability)
    width = kernel_width(graph.dim, inlier_probability) if kernel_k is None else float(kernel_k)
    if not width > 0.0:
        raise ValueError(f"kernel_k must be positive, got {kernel_k}")
    problem = _build(graph, robust, width)
    lm = _lm_params(max_iterations, relative_error_tol)
    n_loops = len(problem.loop_index)
    start = time.perf_counter()
    if robust.startswith("gnc") and n_loops:
        values, iterations, all_weights = _solve_gnc(problem, robust, lm, inlier_probability)
        weights = all_weights[list(problem.loop_index)]
        accepted = weights > 0.5
    else:
        # "none", the M-estimators (kernels live in the factors), and GNC without loops to judge
        values, iterations = _solve_lm(problem, lm)
        weights, accepted = np.ones(n_loops), np.ones(n_loops, dtype=bool)
    seconds = time.perf_counter() - start
    residuals = np.array(
        [np.sqrt(2.0 * problem.reference.at(k).error(values)) for k in problem.loop_index], dtype=np.float64
    )
    if robust in ("huber", "cauchy"):
        estimator = _estimator(robust, width)
        # The kernel sees the whitened error of the belief-scaled factor.
        scaled = residuals * np.sqrt(np.asarray(problem.loop_scale, dtype=np.float64))
        weights = np.array([estimator.weight(float(r)) for r in scaled], dtype=np.float64)
        accepted = weights >= 0.5
    return OptimizationResult(
        poses=_poses(values, len(graph), graph.dim),
        loop_weights=np.asarray(weights, dtype=np.float64).reshape(n_loops),
        loop_accepted=np.asarray(accepted, dtype=bool).reshape(n_loops),
        loop_residuals=residuals.reshape(n_loops),
        iterations=iterations,
        initial_error=float(problem.reference.error(problem.initial)),
        final_error=float(problem.reference.error(values)),
        seconds=seconds,
        robust=robust,
    )
