"""Batch solve of a pose graph (``optimize``) and its outcome per loop.

See the ``backend.gtsam_adapter`` docstring for the options, the weights and the accept rules.
"""

from __future__ import annotations

import time

import gtsam
import numpy as np
from scipy.stats import chi2

from loopgraph.backend.config import SINGLE_SOLVE_OPTIONS
from loopgraph.backend.gtsam_adapter.factors import MIN_BELIEF, Problem, build, kernel_width, m_estimator
from loopgraph.backend.gtsam_adapter.solvers import lm_params, solve_gnc, solve_lm
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph


def _poses(values: gtsam.Values, n: int, dim: int) -> np.ndarray:
    get = values.atPose2 if dim == 3 else values.atPose3
    return np.stack([get(k).matrix() for k in range(n)])


def check_arguments(graph: PoseGraph, robust: str, max_iterations: int, inlier_probability: float) -> None:
    if robust not in SINGLE_SOLVE_OPTIONS:
        raise ValueError(f"unknown robust option {robust!r}; choose one of {', '.join(SINGLE_SOLVE_OPTIONS)}")
    if len(graph) == 0:
        raise ValueError("cannot optimise a pose graph with zero nodes")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
    if not 0.0 < inlier_probability < 1.0:
        raise ValueError(f"inlier_probability must be in (0, 1), got {inlier_probability}")


def _loop_outcome(problem: Problem, base: str, values: gtsam.Values, gnc_weights: np.ndarray | None,
                  residuals: np.ndarray, beliefs: np.ndarray, width: float, phi: float,
                  gate: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Weight and accepted flag of every loop (see the package docstring); rejected loops get 0."""
    weights, accepted = np.zeros(len(residuals)), np.zeros(len(residuals), dtype=bool)
    kept = np.asarray(problem.kept, dtype=int)
    r, b = residuals[kept], np.maximum(beliefs[kept], MIN_BELIEF)
    if base == "none":
        w, ok = np.ones(len(kept)), np.ones(len(kept), dtype=bool)
    elif base in ("huber", "cauchy"):
        estimator = m_estimator(base, width)
        # The kernel sees the whitened error of the belief-scaled factor.
        scaled = r * np.sqrt(np.asarray(problem.loop_scale, dtype=np.float64)[kept])
        w = np.array([estimator.weight(float(x)) for x in scaled], dtype=np.float64)
        ok = w >= 0.5
    elif base == "dcs":
        w, ok = np.minimum(1.0, 2.0 * phi * b / (phi * b + r**2)), r**2 <= gate
    elif base == "switchable":
        w = np.clip([values.atVector(key)[0] for key in problem.switch_keys], 0.0, 1.0)
        ok = w >= b / (1.0 + gate)
    else:
        w = gnc_weights if gnc_weights is not None else np.ones(len(kept))
        ok = w > 0.5
    weights[kept], accepted[kept] = w, ok
    return weights, accepted


def optimize(
    graph: PoseGraph,
    robust: str = "gnc",
    *,
    max_iterations: int = 100,
    relative_error_tol: float = 1e-6,
    inlier_probability: float = 0.99,
    kernel_k: float | None = None,
    dcs_phi: float = 1.0,
    keep: np.ndarray | None = None,
) -> OptimizationResult:
    """Optimise a pose graph, optionally robust to wrong loop closures.

    Parameters
    ----------
    graph : PoseGraph
        Initial poses ``(N, 3, 3)`` or ``(N, 4, 4)`` and constraints; N >= 1.
    robust : str
        One of ``SINGLE_SOLVE_OPTIONS`` (see the package docstring; ``"staged"`` is ``backend.staged``).
    max_iterations : int
        Levenberg--Marquardt iteration limit (per LM solve inside GNC).
    relative_error_tol : float
        LM stops when the relative decrease of the error falls below this.
    inlier_probability : float
        Chi-square probability ``p`` of the inlier gate: GNC thresholds, the default Huber /
        Cauchy width and the DCS / switchable acceptance.
    kernel_k : float, optional
        Huber / Cauchy width in Mahalanobis units; default ``kernel_width(dim, inlier_probability)``.
    dcs_phi : float
        DCS ``Phi`` [squared Mahalanobis units], > 0.
    keep : ndarray, shape (L,), bool, optional
        Loops (in ``graph.loops`` order) an outlier-rejection stage kept (``backend.rejection``);
        the others are left out of the solve (weight 0, not accepted, residual still reported).
        Default: every loop.

    Returns
    -------
    OptimizationResult
        Poses in the input's shape; per-loop weights, flags and Mahalanobis residuals in
        ``graph.loops`` order; errors of the reference Gaussian graph.

    Raises
    ------
    ValueError
        Unknown ``robust``, an empty graph, nodes not linked to an anchor, a non-positive
        width or ``Phi``, or an information matrix that is not symmetric positive definite.
    """
    check_arguments(graph, robust, max_iterations, inlier_probability)
    width = kernel_width(graph.dim, inlier_probability) if kernel_k is None else float(kernel_k)
    if not width > 0.0 or not dcs_phi > 0.0:
        raise ValueError(f"kernel_k and dcs_phi must be positive, got {kernel_k} and {dcs_phi}")
    base = robust
    start = time.perf_counter()
    n_loops = len(graph.loops)
    keep = np.ones(n_loops, dtype=bool) if keep is None else np.asarray(keep, dtype=bool).reshape(n_loops)
    problem = build(graph, base, width, dcs_phi, keep)
    lm = lm_params(max_iterations, relative_error_tol)
    gnc_weights = None
    if base.startswith("gnc") and problem.kept:
        values, iterations, all_weights = solve_gnc(problem, base, lm, inlier_probability)
        gnc_weights = all_weights[list(problem.solve_loop_index)]
    else:
        # "none", the kernels (they live in the factors), switches, and GNC without loops to judge
        values, iterations = solve_lm(problem, lm)
    seconds = time.perf_counter() - start
    settings = (width, dcs_phi, float(chi2.ppf(inlier_probability, graph.dim)))
    return make_result(graph, problem, base, values, gnc_weights, settings, iterations, seconds, robust)


def make_result(graph: PoseGraph, problem: Problem, base: str, values: gtsam.Values,
                gnc_weights: np.ndarray | None, settings: tuple[float, float, float], iterations: int,
                seconds: float, robust: str) -> OptimizationResult:  # fmt: skip
    """The plain result of a solve; ``settings`` is (kernel width, DCS Phi, chi-square gate)."""
    n_loops = len(problem.loop_index)
    residuals = np.array(
        [np.sqrt(2.0 * problem.reference.at(k).error(values)) for k in problem.loop_index], dtype=np.float64
    ).reshape(n_loops)
    beliefs = np.array([c.belief for c in graph.loops], dtype=np.float64).reshape(n_loops)
    weights, accepted = _loop_outcome(problem, base, values, gnc_weights, residuals, beliefs, *settings)
    return OptimizationResult(
        poses=_poses(values, len(graph), graph.dim),
        loop_weights=weights,
        loop_accepted=accepted,
        loop_residuals=residuals,
        iterations=iterations,
        initial_error=float(problem.reference.error(problem.initial)),
        final_error=float(problem.reference.error(values)),
        seconds=seconds,
        robust=robust,
    )
