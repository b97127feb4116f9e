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
``"dcs"``
    Dynamic covariance scaling (Agarwal et al. 2013) as gtsam's ``mEstimator.DCS`` on the loop
    factors, ``Phi = dcs_phi`` (default 1.0, the paper's value) in squared Mahalanobis units.
    Measured in gtsam 4.3: ``weight(r) = s^2`` with ``s = min(1, 2 Phi / (Phi + r^2))``.
    ``loop_weights`` are the scale ``s``; accepted means ``r^2 <= chi2.ppf(p, d)`` (the loop fits
    at the solution, GNC's gate).
``"switchable"``
    Switchable constraints (Suenderhauf & Protzel 2012): a scalar switch ``s`` per loop, the loop
    error multiplied by ``s`` (linear switch function) in a ``gtsam.CustomFactor``, and a Gaussian
    switch prior ``N(belief, SWITCH_PRIOR_SIGMA^2)`` (sigma 1, the paper's value). At a solution
    ``s = belief / (1 + sigma^2 r^2)`` (r the loop's Mahalanobis residual), so ``s`` stays in
    [0, 1] without clamping. ``loop_weights`` are ``s``; accepted means
    ``s >= belief / (1 + chi2.ppf(p, d))``: the same chi-square gate as GNC and DCS.
    DCS and switches judge each loop at the current estimate: from an initial guess whose drift
    gives the correct loops residuals far above the gate (measured: ring, and a square walk
    with heading bias) they switch the correct loops off at once and stay at the odometry.
    The solve is gtsam's Levenberg--Marquardt loop run from Python (``_python_lm``; same steps,
    same result to the bit, measured), because inside gtsam's C++ loop pybind11 hands each
    ``CustomFactor`` callback a *copy* of the whole ``Values`` (measured: 90 us a call at 1000
    variables, 690 us at 4000), which made a switchable iteration cost O(variables x loops).
``"gnc"``, ``"gnc-gm"``
    ``gtsam.GncLMOptimizer`` with the truncated-least-squares or Geman--McClure loss; odometry
    and prior factors (the anchor included) are known inliers. GNC's inlier threshold is a cost
    threshold on the factor error ``0.5 * r^2``: ``setInlierCostThresholdsAtProbability(p)``
    sets ``0.5 * chi2.ppf(p, d)`` per factor (measured in gtsam 4.3: 5.672 for d = 3 and
    8.406 for d = 6 at p = 0.99, which is also gtsam's default). ``loop_weights`` are
    ``getWeights()`` (computed at GNC's last iterate); accepted means weight > 0.5. TLS weights
    end binary. Geman--McClure's end at ``(c / (c + 0.5 r^2))^2`` for threshold ``c``, so
    weight > 0.5 is a stricter gate, ``0.5 r^2 < 0.414 c``: r < 2.17 for SE(2), 2.64 for SE(3).
``"pcm+NAME"``
    Pairwise consistency maximisation (``backend.pcm``, Mangelson et al. 2018) first: loops
    outside the maximum clique of pairwise-consistent loops are dropped (weight 0, not
    accepted), the rest are solved with ``NAME``; ``pcm_probability`` (0.99) sets the pairwise
    chi-square gate. Residuals of dropped loops are still reported at the solution.

Belief
------
A constraint's ``belief`` (prior probability that a loop is correct) is the switch prior mean
(and initial switch value) for ``"switchable"``; for ``"dcs"`` it scales ``Phi`` (``Phi *
max(belief, MIN_BELIEF)``: DCS is the closed form of a switch prior whose precision is ``Phi``).
It scales the information of loop factors for ``"none"``, ``"huber"`` and ``"cauchy"``
(``information * max(belief, MIN_BELIEF)``: a loop believed half as much counts half as much;
the floor keeps the noise model positive definite). GNC ignores it: GNC decides inlier or
outlier from the residuals alone, and scaling the information would *raise* the chance that a
doubtful loop passes the chi-square gate. Odometry and prior beliefs are not used.

Errors and residuals
--------------------
``initial_error``, ``final_error`` and ``loop_residuals`` are measured on the *reference*
Gaussian graph (stated information, no kernel, no belief scaling, anchor included), so they
compare across options; ``loop_residuals`` are the Mahalanobis norms ``sqrt(2 * error)``.

GNC stopping
------------
GNC's relative cost tolerance is ``GNC_COST_TOL`` (1e-8) instead of gtsam's 1e-5, which was
measured to stop GNC-TLS after 3 iterations with every loop weight near 0 (all loops rejected)
when every loop starts far from consistent. GNC's own iteration limit stays at gtsam's 100.
In the measured runs GNC-TLS stopped when its weights were binary (``weightsTol`` 1e-4) and
GNC-GM stops when its control parameter reaches 1: the cost tolerance is not what makes GNC
slow. What does: gtsam starts every GNC step's LM solve at the *initial* values, and from a
drifted initial guess each solve takes tens of iterations (measured, manhattan + 100 outliers:
28 GNC steps, 643 LM iterations, 884 linear solves, 30 s; with 1000 outliers each linear solve
costs ~0.4 s instead of ~0.035 s). Measured there and kept out
(``scripts/bench_solver_speed.py``): an inner relative tolerance of 1e-4 or at most 20 inner
iterations (1.35x faster) and warm-starting each step at the previous solution (1.8x) change the
accept / reject decisions (one more correct loop kept; warm starts on manhattan + 1000: 8 wrong
loops accepted, ATE 26 m against 12 m); 1e-5 keeps them but gains only 1.25x.

Iterations
----------
Levenberg--Marquardt iterations (accepted steps) for ``"none"``, the kernels and switches; for
GNC the outer GNC iterations (each a full LM solve; 0 when GNC stops at once because every loop
already fits), which gtsam 4.3 reports only in its verbose summary: it is read from file
descriptor 1 during the solve (so other output of the process in that window is swallowed), and
is -1 if fd 1 cannot be redirected. A robust option on a graph without loops is a plain LM solve.

Incremental
-----------
``optimize_incremental`` adds node k with every constraint whose larger index is k, one iSAM2
update per node (Gauss--Newton steps, ``relinearizeThreshold`` 0.01 and ``relinearizeSkip`` 1
by default, as gtsam's City10000 example), then runs ``final_updates`` extra updates without new
factors so the last relinearisations settle. Kernels ("none", "huber", "cauchy", "dcs") live in
the factors; switchable and GNC need the batch solver.
"""

from __future__ import annotations

import contextlib
import math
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
from frontend.geometry import relative, se2_params

__all__ = [
    "ROBUST_OPTIONS",
    "BASE_OPTIONS",
    "INCREMENTAL_OPTIONS",
    "ANCHOR_SIGMA",
    "MIN_BELIEF",
    "GNC_COST_TOL",
    "SWITCH_PRIOR_SIGMA",
    "kernel_width",
    "optimize",
    "optimize_incremental",
]

BASE_OPTIONS = ("none", "huber", "cauchy", "gnc", "gnc-gm", "dcs", "switchable")
ROBUST_OPTIONS = BASE_OPTIONS + tuple(f"pcm+{name}" for name in BASE_OPTIONS)
INCREMENTAL_OPTIONS = ("none", "huber", "cauchy", "dcs")

SWITCH_PRIOR_SIGMA = 1.0
"""Standard deviation of each switch variable's prior (Suenderhauf & Protzel's Xi = 1)."""

ANCHOR_SIGMA = 1e-6
"""Standard deviation [m, rad] per tangent component of the prior that anchors node 0."""

MIN_BELIEF = 1e-6
"""Floor of the belief that scales a loop's information, keeping the noise model invertible."""

GNC_COST_TOL = 1e-8
"""GNC's relative cost tolerance between outer iterations (see "GNC stopping" above): with a tiny
control parameter the weighted cost barely changes between iterations, which gtsam's 1e-5 takes
for convergence."""

_LM_MIN_MODEL_FIDELITY = 1e-3
"""gtsam's default ``minModelFidelity`` (printed by ``LevenbergMarquardtParams.print``; not wrapped)."""

_GNC_LOSS = {"gnc": gtsam.GncLossType.TLS, "gnc-gm": gtsam.GncLossType.GM}
_GNC_ITERATIONS = re.compile(rb"final iterations:\s*(\d+)")
_GNC_EARLY_STOP = b"maximum residual at initialization is small"


@dataclass(frozen=True)
class _Problem:
    """The gtsam side of a pose graph.

    ``solve`` is what the optimiser sees (robust kernels, belief scaling, switches, only the
    loops kept by PCM); ``reference`` is the plain Gaussian graph of every constraint, used for
    errors and residuals. ``loop_index`` lists the reference factor index of each loop in
    ``PoseGraph.loops`` order; ``kept`` the loop positions present in ``solve`` and
    ``solve_loop_index`` their factor indices there; ``inlier_index`` the solve indices of the
    odometry and prior factors; ``switch_keys`` the switch variable of each kept loop.
    """

    solve: gtsam.NonlinearFactorGraph
    reference: gtsam.NonlinearFactorGraph
    initial: gtsam.Values
    loop_index: tuple[int, ...]
    kept: tuple[int, ...]
    solve_loop_index: tuple[int, ...]
    inlier_index: tuple[int, ...]
    loop_scale: tuple[float, ...]
    switch_keys: tuple[int, ...]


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


def _switchable(c: Constraint, noise, switch_key: int):
    """Loop factor whose error is ``s * Log(Z^-1 T_i^-1 T_j)``, ``s`` the switch at ``switch_key``.

    The between error and its Jacobians come from a unit-noise ``BetweenFactor`` linearised at
    the current values (so SE(2) and SE(3) share one code path); the Jacobian in ``s`` is the
    between error itself. ``noise`` (the loop's Gaussian) whitens the product. Solve graphs
    holding these factors with ``_python_lm``: under gtsam's C++ optimiser every call pays for a
    copy of the whole ``Values``. A closed-form SE(2) body in Python was measured slower than
    this one (~15 us against ~9 us per linearisation; a callback doing nothing costs ~4 us).
    """
    between = _factor(c, gtsam.noiseModel.Unit.Create(c.dim))
    d = c.dim

    def error(_, values, jacobians):
        s = values.atVector(switch_key)[0]
        if jacobians is None:
            return s * between.unwhitenedError(values)
        A, b = between.linearize(values).jacobian()
        e = -b  # unit noise: b = -error
        jacobians[0], jacobians[1] = s * A[:, :d], s * A[:, d:]
        jacobians[2] = e.reshape(d, 1)
        return s * e

    return gtsam.CustomFactor(noise, [c.i, c.j, switch_key], error)


def _loop_noise(c: Constraint, base: str, width: float, phi: float):
    """Noise model of a loop factor for a kernel option, and its information scale."""
    scale = max(c.belief, MIN_BELIEF) if base in ("none", "huber", "cauchy") else 1.0
    noise = gtsam.noiseModel.Gaussian.Information(scale * c.information)
    if base in ("huber", "cauchy"):
        noise = gtsam.noiseModel.Robust.Create(_estimator(base, width), noise)
    elif base == "dcs":
        noise = gtsam.noiseModel.Robust.Create(_dcs(phi, c.belief), noise)
    return noise, scale


def _dcs(phi: float, belief: float):
    return gtsam.noiseModel.mEstimator.DCS.Create(phi * max(belief, MIN_BELIEF))


def _build(
    graph: PoseGraph, base: str, width: float, phi: float = 1.0, keep: np.ndarray | None = None
) -> _Problem:
    """Factor graphs and initial values for a base option; loops with ``keep[l]`` false are left out."""
    constraints = list(graph.constraints) + _anchor(graph)
    _check_anchored(graph, {c.i for c in constraints if c.kind == "prior"})
    solve, reference = gtsam.NonlinearFactorGraph(), gtsam.NonlinearFactorGraph()
    initial = gtsam.Values()
    for n, T in enumerate(graph.poses):
        initial.insert(n, _to_gtsam(T))
    keep = np.ones(len(graph.loops), dtype=bool) if keep is None else keep
    loop_index, kept, solve_loop_index, inlier_index, loop_scale, switch_keys = [], [], [], [], [], []
    for k, c in enumerate(constraints):
        _check_information(c)
        gaussian = gtsam.noiseModel.Gaussian.Information(c.information)
        reference.add(_factor(c, gaussian))
        if c.kind != "loop":
            inlier_index.append(solve.size())
            solve.add(_factor(c, gaussian))
            continue
        position = len(loop_index)
        loop_index.append(k)
        noise, scale = _loop_noise(c, base, width, phi)
        loop_scale.append(scale)
        if not keep[position]:
            continue
        kept.append(position)
        solve_loop_index.append(solve.size())
        if base == "switchable":
            key = gtsam.symbol("s", position)
            switch_keys.append(key)
            initial.insert(key, np.array([c.belief]))
            solve.add(_switchable(c, gaussian, key))
            prior = gtsam.noiseModel.Isotropic.Sigma(1, SWITCH_PRIOR_SIGMA)
            solve.add(gtsam.PriorFactorVector(key, np.array([c.belief]), prior))
        else:
            solve.add(_factor(c, noise))
    lists = (loop_index, kept, solve_loop_index, inlier_index, loop_scale, switch_keys)
    return _Problem(solve, reference, initial, *map(tuple, lists))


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
    if problem.switch_keys:  # CustomFactor callbacks: see _python_lm
        return _python_lm(problem.solve, problem.initial, lm)
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.solve, problem.initial, lm)
    values = optimizer.optimize()
    return values, int(optimizer.iterations())


def _python_lm(
    graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, params: gtsam.LevenbergMarquardtParams
) -> tuple[gtsam.Values, int]:
    """gtsam 4.3's ``LevenbergMarquardtOptimizer.optimize`` for ``_lm_params`` settings, looped in Python.

    Why: pybind11 passes a ``Values`` to a ``CustomFactor`` callback by reference only when that
    ``Values`` is a Python object; the C++ optimiser's own ``Values`` are copied whole into every
    callback. Here every ``Values`` the factors see (the initial one, each retract) is a Python
    object. The steps are gtsam's (measured to give the same iterates to the bit): COLAMD
    ordering of ``graph``; per iteration one linearisation, then damped solves (a prior
    ``sqrt(lambda) I`` on every variable, multifrontal Cholesky) until a step is accepted
    (model fidelity above ``_LM_MIN_MODEL_FIDELITY``; lambda / lambdaFactor after a success,
    * lambdaFactor after a failure), the step's cost change is below ``relativeErrorTol`` times
    the error (stop), or lambda reaches lambdaUpperBound (stop); the outer stop is gtsam's
    ``checkConvergence`` (relative, absolute and total error tolerances) or ``maxIterations``.
    Only the defaults of ``_lm_params`` are supported: fixed lambda factor, no diagonal damping,
    multifrontal Cholesky with COLAMD.

    Returns the values and the number of accepted steps (gtsam's ``iterations()``).
    """
    defaults = (params.getUseFixedLambdaFactor(), params.getDiagonalDamping(),
                params.getLinearSolverType(), params.getOrderingType())  # fmt: skip
    if defaults != (True, False, "MULTIFRONTAL_CHOLESKY", "COLAMD"):
        raise ValueError(f"_python_lm supports only gtsam's default damping and solver, got {defaults}")
    ordering = graph.orderingCOLAMD()
    values, error = initial, graph.error(initial)
    lam, factor = params.getlambdaInitial(), params.getlambdaFactor()
    lam_min, lam_max = params.getlambdaLowerBound(), params.getlambdaUpperBound()
    rel_tol, abs_tol = params.getRelativeErrorTol(), params.getAbsoluteErrorTol()
    err_tol = params.getErrorTol()
    dims = dict(sorted(values.dims().items()))  # gtsam adds the damping priors in key order
    eye = {d: np.eye(d) for d in set(dims.values())}
    zeros = {d: np.zeros(d) for d in eye}
    zero = values.zeroVectors()
    iterations = 0
    if error <= err_tol or params.getMaxIterations() <= 0:
        return values, 0
    while True:
        previous = error
        linear = graph.linearize(values)
        old_linear_error = linear.error(zero)
        while True:  # gtsam's tryLambda until it returns true
            damped = linear.clone()
            models = {d: gtsam.noiseModel.Isotropic.Sigma(d, 1.0 / math.sqrt(lam)) for d in eye}
            for key, d in dims.items():
                damped.add(gtsam.JacobianFactor(key, eye[d], zeros[d], models[d]))
            try:
                delta = damped.optimize(ordering)
            except RuntimeError as exc:  # gtsam's IndeterminantLinearSystemException: raise lambda
                if "ndetermin" not in str(exc):
                    raise
                delta = None
            accepted = stop = False
            if delta is not None:
                linear_change = old_linear_error - linear.error(delta)
                if linear_change >= 0.0:
                    trial = values.retract(delta)
                    trial_error = graph.error(trial)
                    change = error - trial_error
                    if linear_change > np.finfo(float).eps * old_linear_error:
                        accepted = change / linear_change > _LM_MIN_MODEL_FIDELITY
                    stop = abs(change) < rel_tol * error
            if accepted:
                values, error, lam = trial, trial_error, max(lam_min, lam / factor)
                iterations += 1
                break
            if stop:
                break
            lam *= factor
            if lam >= lam_max:
                break
        decrease = previous - error
        if iterations >= params.getMaxIterations() or not np.isfinite(previous) or error <= err_tol:
            break
        if (rel_tol and decrease / previous <= rel_tol) or decrease <= abs_tol:
            break
    return values, iterations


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


def _loop_outcome(problem: _Problem, base: str, values: gtsam.Values, gnc_weights: np.ndarray | None,
                  residuals: np.ndarray, beliefs: np.ndarray, width: float, phi: float,
                  gate: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Weight and accepted flag of every loop (see the module docstring); PCM-dropped loops get 0."""
    weights, accepted = np.zeros(len(residuals)), np.zeros(len(residuals), dtype=bool)
    kept = np.asarray(problem.kept, dtype=int)
    r, b = residuals[kept], np.maximum(beliefs[kept], MIN_BELIEF)
    if base == "none":
        w, ok = np.ones(len(kept)), np.ones(len(kept), dtype=bool)
    elif base in ("huber", "cauchy"):
        estimator = _estimator(base, width)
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


def _split(robust: str) -> tuple[bool, str]:
    """(PCM first?, base option) of a robust name."""
    return (True, robust[4:]) if robust.startswith("pcm+") else (False, robust)


def optimize(
    graph: PoseGraph,
    robust: str = "gnc",
    *,
    max_iterations: int = 100,
    relative_error_tol: float = 1e-6,
    inlier_probability: float = 0.99,
    kernel_k: float | None = None,
    dcs_phi: float = 1.0,
    pcm_probability: float = 0.99,
    pcm_keep: np.ndarray | None = None,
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
        Chi-square probability ``p`` of the inlier gate: GNC thresholds, the default Huber /
        Cauchy width and the DCS / switchable acceptance.
    kernel_k : float, optional
        Huber / Cauchy width in Mahalanobis units; default ``kernel_width(dim, inlier_probability)``.
    dcs_phi : float
        DCS ``Phi`` [squared Mahalanobis units], > 0.
    pcm_probability : float
        Chi-square probability of PCM's pairwise gate (``"pcm+"`` options only).
    pcm_keep : ndarray, shape (L,), bool, optional
        PCM's decision when already made (``backend.pcm.pcm_inliers`` on this graph), e.g. by a
        benchmark running several ``"pcm+"`` options on one graph; not timed then.

    Returns
    -------
    OptimizationResult
        Poses in the input's shape; per-loop weights, flags and Mahalanobis residuals in
        ``graph.loops`` order; errors of the reference Gaussian graph. ``seconds`` includes PCM.

    Raises
    ------
    ValueError
        Unknown ``robust``, an empty graph, nodes not linked to an anchor, a non-positive
        width or ``Phi``, or an information matrix that is not symmetric positive definite.
    """
    _check_arguments(graph, robust, max_iterations, inlier_probability)
    width = kernel_width(graph.dim, inlier_probability) if kernel_k is None else float(kernel_k)
    if not width > 0.0 or not dcs_phi > 0.0:
        raise ValueError(f"kernel_k and dcs_phi must be positive, got {kernel_k} and {dcs_phi}")
    use_pcm, base = _split(robust)
    start = time.perf_counter()
    n_loops = len(graph.loops)
    keep = np.ones(n_loops, dtype=bool)
    if use_pcm and pcm_keep is not None:
        keep = np.asarray(pcm_keep, dtype=bool).reshape(n_loops)
    elif use_pcm and n_loops:
        from backend.pcm import pcm_inliers

        keep = pcm_inliers(graph, pcm_probability)
    problem = _build(graph, base, width, dcs_phi, keep)
    lm = _lm_params(max_iterations, relative_error_tol)
    gnc_weights = None
    if base.startswith("gnc") and problem.kept:
        values, iterations, all_weights = _solve_gnc(problem, base, lm, inlier_probability)
        gnc_weights = all_weights[list(problem.solve_loop_index)]
    else:
        # "none", the kernels (they live in the factors), switches, and GNC without loops to judge
        values, iterations = _solve_lm(problem, lm)
    seconds = time.perf_counter() - start
    settings = (width, dcs_phi, float(chi2.ppf(inlier_probability, graph.dim)))
    return _result(graph, problem, base, values, gnc_weights, settings, iterations, seconds, robust)


def _result(graph: PoseGraph, problem: _Problem, base: str, values: gtsam.Values,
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
    _check_arguments(graph, robust, 1, inlier_probability)
    width = kernel_width(graph.dim, inlier_probability)
    problem = _build(graph, robust, width, dcs_phi)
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
        values.insert(n, _to_gtsam(guess))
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
    result = _result(graph, problem, robust, estimate, None, settings, updates, seconds, robust)
    return result, step_seconds
