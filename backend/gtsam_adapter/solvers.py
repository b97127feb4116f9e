"""Solvers of a ``Problem``: gtsam's Levenberg--Marquardt, the same loop run from Python, and GNC.

See the ``backend.gtsam_adapter`` docstring for why switchable graphs use the Python loop and how
GNC stops and reports its iterations.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import tempfile
from collections.abc import Iterator

import gtsam
import numpy as np

from loopgraph.backend.gtsam_adapter.factors import Problem

GNC_COST_TOL = 1e-8
"""GNC's relative cost tolerance between outer iterations (see "GNC stopping" in the package
docstring): with a tiny control parameter the weighted cost barely changes between iterations,
which gtsam's 1e-5 takes for convergence."""

_LM_MIN_MODEL_FIDELITY = 1e-3
"""gtsam's default ``minModelFidelity`` (printed by ``LevenbergMarquardtParams.print``; not wrapped)."""

_GNC_LOSS = {"gnc": gtsam.GncLossType.TLS, "gnc-gm": gtsam.GncLossType.GM}
_GNC_ITERATIONS = re.compile(rb"final iterations:\s*(\d+)")
_GNC_EARLY_STOP = b"maximum residual at initialization is small"


def lm_params(max_iterations: int, relative_error_tol: float) -> gtsam.LevenbergMarquardtParams:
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


def solve_lm(problem: Problem, lm: gtsam.LevenbergMarquardtParams) -> tuple[gtsam.Values, int]:
    if problem.switch_keys:  # CustomFactor callbacks: see _python_lm
        return _python_lm(problem.solve, problem.initial, lm)
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.solve, problem.initial, lm)
    values = optimizer.optimize()
    return values, int(optimizer.iterations())


def _python_lm(
    graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, params: gtsam.LevenbergMarquardtParams
) -> tuple[gtsam.Values, int]:
    """gtsam 4.3's ``LevenbergMarquardtOptimizer.optimize`` for ``lm_params`` settings, looped in Python.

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
    Only the defaults of ``lm_params`` are supported: fixed lambda factor, no diagonal damping,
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


def solve_gnc(
    problem: Problem, robust: str, lm: gtsam.LevenbergMarquardtParams, inlier_probability: float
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
