"""The gtsam side of a pose graph: ``PoseGraph`` constraints as factors, noise models and kernels.

See the ``backend.gtsam_adapter`` docstring for the robust options and the belief.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import networkx as nx
import numpy as np
from scipy.stats import chi2

from loopgraph.backend.pose_graph import Constraint, PoseGraph
from loopgraph.frontend.geometry import se2_params

SWITCH_PRIOR_SIGMA = 1.0
"""Standard deviation of each switch variable's prior (Suenderhauf & Protzel's Xi = 1)."""

ANCHOR_SIGMA = 1e-6
"""Standard deviation [m, rad] per tangent component of the prior that anchors node 0."""

MIN_BELIEF = 1e-6
"""Floor of the belief that scales a loop's information, keeping the noise model invertible."""


@dataclass(frozen=True)
class Problem:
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


def to_gtsam(T: np.ndarray):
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
    measured = to_gtsam(c.T_i_j)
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
    holding these factors with ``solvers._python_lm``: under gtsam's C++ optimiser every call pays for a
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


def _loop_noise(c: Constraint, base: str, width: float, phi: float, gaussian):
    """Noise model of a loop factor for a kernel option; ``gaussian`` is the loop's plain noise
    model, reused when the information is not scaled (measured: the DCS factors of city10000
    build in 0.12-0.16 s CPU so, in 0.24-0.28 s with a new noise model each)."""
    scale = max(c.belief, MIN_BELIEF) if base in ("none", "huber", "cauchy") else 1.0
    noise = gaussian if scale == 1.0 else gtsam.noiseModel.Gaussian.Information(scale * c.information)
    if base in ("huber", "cauchy"):
        noise = gtsam.noiseModel.Robust.Create(m_estimator(base, width), noise)
    elif base == "dcs":
        noise = gtsam.noiseModel.Robust.Create(_dcs(phi, c.belief), noise)
    return noise


def _between_with_noise(factor, c: Constraint, noise):
    """Between factor of loop ``c`` with another noise model, reusing ``factor``'s measurement."""
    cls = gtsam.BetweenFactorPose2 if c.dim == 3 else gtsam.BetweenFactorPose3
    return cls(c.i, c.j, factor.measured(), noise)


def _dcs(phi: float, belief: float):
    return gtsam.noiseModel.mEstimator.DCS.Create(phi * max(belief, MIN_BELIEF))


@dataclass(frozen=True)
class _Gaussian:
    """The checked constraints of a graph (anchor excluded) and their plain Gaussian factors."""

    constraints: tuple[Constraint, ...]
    noises: tuple
    factors: tuple


_last_gaussian: list[_Gaussian] = []
"""The latest ``_gaussian_factors`` answer: a solve sequence on one graph (``backend.staged``
solves it up to ten times, from other initial poses and with other loops) builds its factors
once. Measured on manhattan: building costs 3.4x a least-squares solve."""


def _gaussian_factors(graph: PoseGraph) -> _Gaussian:
    """Check every constraint and make its Gaussian factor; reused while ``graph.constraints``
    is the same tuple object (``PoseGraph.with_poses`` keeps it)."""
    if _last_gaussian and _last_gaussian[0].constraints is graph.constraints:
        return _last_gaussian[0]
    _check_anchored(graph, {c.i for c in graph.constraints if c.kind == "prior"} or {0})
    noises, factors = [], []
    for c in graph.constraints:
        _check_information(c)
        noises.append(gtsam.noiseModel.Gaussian.Information(c.information))
        factors.append(_factor(c, noises[-1]))
    _last_gaussian[:] = [_Gaussian(graph.constraints, tuple(noises), tuple(factors))]
    return _last_gaussian[0]


def _initial_values(poses: np.ndarray) -> gtsam.Values:
    """``Values`` holding node k at ``poses[k]`` (SE(2) parameters in one vectorised call)."""
    initial = gtsam.Values()
    if poses.shape[1] == 3:
        for n, (x, y, theta) in enumerate(se2_params(poses).tolist()):
            initial.insert(n, gtsam.Pose2(x, y, theta))
        return initial
    for n, T in enumerate(poses):
        initial.insert(n, to_gtsam(T))
    return initial


def build(
    graph: PoseGraph, base: str, width: float, phi: float = 1.0, keep: np.ndarray | None = None
) -> Problem:
    """Factor graphs and initial values for a base option; loops with ``keep[l]`` false are left out."""
    gaussian_parts = _gaussian_factors(graph)
    anchor = tuple(_anchor(graph))  # at this graph's initial pose of node 0
    anchor_noises = tuple(gtsam.noiseModel.Gaussian.Information(c.information) for c in anchor)
    noises = gaussian_parts.noises + anchor_noises
    factors = gaussian_parts.factors + tuple(map(_factor, anchor, anchor_noises))
    constraints = gaussian_parts.constraints + anchor
    solve, reference = gtsam.NonlinearFactorGraph(), gtsam.NonlinearFactorGraph()
    initial = _initial_values(graph.poses)
    keep = np.ones(len(graph.loops), dtype=bool) if keep is None else keep
    loop_index, kept, solve_loop_index, inlier_index, loop_scale, switch_keys = [], [], [], [], [], []
    for k, c in enumerate(constraints):
        gaussian = noises[k]
        reference.add(factors[k])
        if c.kind != "loop":
            inlier_index.append(solve.size())
            solve.add(factors[k])
            continue
        position = len(loop_index)
        loop_index.append(k)
        scale = max(c.belief, MIN_BELIEF) if base in ("none", "huber", "cauchy") else 1.0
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
        elif base == "none" and scale == 1.0:
            solve.add(factors[k])  # the plain Gaussian factor itself
        else:
            solve.add(_between_with_noise(factors[k], c, _loop_noise(c, base, width, phi, gaussian)))
    lists = (loop_index, kept, solve_loop_index, inlier_index, loop_scale, switch_keys)
    return Problem(solve, reference, initial, *map(tuple, lists))


def m_estimator(robust: str, width: float):
    if robust == "huber":
        return gtsam.noiseModel.mEstimator.Huber.Create(width)
    return gtsam.noiseModel.mEstimator.Cauchy.Create(width)
