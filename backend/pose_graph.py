"""The pose graph: odometry and loop constraints between frame poses, and a solve's result.

Plain data only; ``backend.gtsam_adapter`` turns it into a GTSAM factor graph and back.
Tangent convention (as GTSAM): ``(x, y, theta)`` for SE(2), ``(rx, ry, rz, x, y, z)`` for SE(3).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from loopgraph.frontend.geometry import inverse, relative
from loopgraph.frontend.types import LoopHypothesis

__all__ = [
    "CONSTRAINT_KINDS",
    "Constraint",
    "PoseGraph",
    "OptimizationResult",
    "odometry_constraints",
    "loop_constraints",
    "build_pose_graph",
    "spanning_tree_poses",
]

CONSTRAINT_KINDS = ("odometry", "loop", "prior")


@dataclass(frozen=True)
class Constraint:
    """A measured relative pose between two graph nodes.

    Attributes
    ----------
    i, j : int
        Node indices; the measurement is ``T_i_j`` (pose of j in the frame of i).
        For ``kind == "prior"`` both are the constrained node and ``T_i_j`` is ``T_world_i``.
    T_i_j : ndarray, shape (3, 3) or (4, 4)
        The measured relative pose.
    information : ndarray, shape (3, 3) or (6, 6)
        Information (inverse covariance) in tangent coordinates.
    kind : str
        ``"odometry"``, ``"loop"`` or ``"prior"``.
    source : str
        What produced it (``"odometry"``, a method name, ``"g2o"`` ...).
    belief : float
        Prior probability in [0, 1] that the constraint is correct (1 for odometry).
    """

    i: int
    j: int
    T_i_j: np.ndarray
    information: np.ndarray
    kind: str = "loop"
    source: str = ""
    belief: float = 1.0

    def __post_init__(self) -> None:
        T = np.asarray(self.T_i_j, dtype=np.float64)
        info = np.asarray(self.information, dtype=np.float64)
        if T.shape not in ((3, 3), (4, 4)):
            raise ValueError(f"constraint {self.i}-{self.j}: T_i_j must be (3, 3) or (4, 4), got {T.shape}")
        dim = 3 if T.shape == (3, 3) else 6
        if info.shape != (dim, dim):
            raise ValueError(
                f"constraint {self.i}-{self.j}: information must be ({dim}, {dim}), got {info.shape}"
            )
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(info))):
            raise ValueError(f"constraint {self.i}-{self.j}: NaN or inf in measurement or information")
        if self.kind not in CONSTRAINT_KINDS:
            raise ValueError(f"constraint kind must be one of {CONSTRAINT_KINDS}, got {self.kind!r}")
        if not 0.0 <= self.belief <= 1.0:
            raise ValueError(f"constraint belief must be in [0, 1], got {self.belief}")
        T.setflags(write=False)
        info.setflags(write=False)
        object.__setattr__(self, "T_i_j", T)
        object.__setattr__(self, "information", info)

    @property
    def dim(self) -> int:
        """Tangent dimension: 3 for SE(2), 6 for SE(3)."""
        return 3 if self.T_i_j.shape == (3, 3) else 6


@dataclass(frozen=True)
class PoseGraph:
    """Initial poses and the constraints between them.

    Attributes
    ----------
    poses : ndarray, shape (N, 3, 3) or (N, 4, 4)
        Initial estimate ``T_world_node`` per node (usually odometry).
    constraints : tuple of Constraint
        Odometry, loop and prior constraints; node indices in ``[0, N)``.
    stamps : ndarray, shape (N,)
        Time of each node [s].
    """

    poses: np.ndarray
    constraints: tuple[Constraint, ...]
    stamps: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] not in ((3, 3), (4, 4)):
            raise ValueError(f"pose graph poses must be (N, 3, 3) or (N, 4, 4), got {poses.shape}")
        n = len(poses)
        stamps = np.arange(n, dtype=np.float64) if self.stamps is None else np.asarray(self.stamps, float)
        if stamps.shape != (n,):
            raise ValueError(f"pose graph stamps must be ({n},), got {stamps.shape}")
        for c in self.constraints:
            if not (0 <= c.i < n and 0 <= c.j < n):
                raise ValueError(f"constraint {c.i}-{c.j} refers to a node outside [0, {n})")
            if c.T_i_j.shape != poses.shape[1:]:
                raise ValueError(f"constraint {c.i}-{c.j} has shape {c.T_i_j.shape}, poses {poses.shape[1:]}")
        poses.setflags(write=False)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "stamps", stamps)
        object.__setattr__(self, "constraints", tuple(self.constraints))

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def dim(self) -> int:
        """Tangent dimension: 3 for SE(2), 6 for SE(3)."""
        return 3 if self.poses.shape[1] == 3 else 6

    @property
    def loops(self) -> tuple[Constraint, ...]:
        """The loop constraints, in the order they appear in ``constraints``."""
        return tuple(c for c in self.constraints if c.kind == "loop")

    def with_constraints(self, constraints: Iterable[Constraint]) -> PoseGraph:
        """A copy of this graph holding other constraints."""
        return PoseGraph(self.poses, tuple(constraints), self.stamps)

    def with_poses(self, poses: np.ndarray) -> PoseGraph:
        """A copy of this graph starting from other initial poses (same shape)."""
        return PoseGraph(poses, self.constraints, self.stamps)


@dataclass(frozen=True)
class OptimizationResult:
    """What a solve returns.

    Attributes
    ----------
    poses : ndarray, shape (N, 3, 3) or (N, 4, 4)
        Optimised ``T_world_node``.
    loop_weights : ndarray, shape (L,)
        Final weight in [0, 1] of each loop constraint of the graph, in ``PoseGraph.loops`` order
        (1 for a plain least-squares solve; the GNC weight, switch value ... otherwise).
    loop_accepted : ndarray, shape (L,), bool
        Whether each loop constraint is kept.
    loop_residuals : ndarray, shape (L,)
        Mahalanobis norm of each loop constraint's error at the solution.
    iterations : int
        Solver iterations.
    initial_error, final_error : float
        Total graph error (0.5 * sum of squared whitened residuals) before and after.
    seconds : float
        Wall time of the solve [s].
    robust : str
        Name of the robust option used.
    step_seconds : ndarray, shape (N,), or None
        Incremental (iSAM2) solves: wall time of the update that added each node [s]; None for
        a batch solve.
    """

    poses: np.ndarray
    loop_weights: np.ndarray
    loop_accepted: np.ndarray
    loop_residuals: np.ndarray
    iterations: int
    initial_error: float
    final_error: float
    seconds: float
    robust: str = "none"
    step_seconds: np.ndarray | None = None


def _odometry_information(noise: np.ndarray, n_increments: int, dim: int) -> np.ndarray:
    """Information of each increment, shape (M, dim, dim), from sigmas or covariances."""
    noise = np.asarray(noise, dtype=np.float64)
    if noise.shape == (dim,):
        return np.broadcast_to(np.diag(1.0 / noise**2), (n_increments, dim, dim))
    if noise.shape == (n_increments, dim, dim):
        info = np.linalg.inv(noise)
        return 0.5 * (info + np.swapaxes(info, 1, 2))
    raise ValueError(
        f"odometry noise must be sigmas ({dim},) or covariances ({n_increments}, {dim}, {dim}), "
        f"got {noise.shape}"
    )


def odometry_constraints(poses: np.ndarray, noise: np.ndarray) -> list[Constraint]:
    """Constraints between consecutive odometry poses.

    Parameters
    ----------
    poses : ndarray, shape (N, 3, 3) or (N, 4, 4)
        Odometry ``T_odom_body`` per node.
    noise : ndarray, shape (d,) or (N - 1, d, d)
        Standard deviation of every increment per tangent component [m, rad] (d = 3 for SE(2),
        6 for SE(3)), or each increment's covariance in its tangent (``backend.odometry_covariance``).
    """
    poses = np.asarray(poses, dtype=np.float64)
    dim = 3 if poses.shape[1:] == (3, 3) else 6
    info = _odometry_information(noise, max(len(poses) - 1, 0), dim)
    return [
        Constraint(k, k + 1, relative(poses[k], poses[k + 1]), info[k], "odometry", "odometry", 1.0)
        for k in range(len(poses) - 1)
    ]


def loop_constraints(hypotheses: Iterable[LoopHypothesis]) -> list[Constraint]:
    """Loop constraints (``i = match``, ``j = query``) from hypotheses that carry a pose.

    The hypothesis score becomes the constraint's belief. Hypotheses without
    ``T_match_query`` or ``information`` are skipped: they give no metric constraint.
    """
    return [
        Constraint(h.match, h.query, h.T_match_query, h.information, "loop", h.method, h.score)
        for h in hypotheses
        if h.T_match_query is not None and h.information is not None
    ]


def build_pose_graph(
    odometry: np.ndarray,
    odometry_noise: np.ndarray,
    hypotheses: Iterable[LoopHypothesis],
    stamps: np.ndarray | None = None,
) -> PoseGraph:
    """Pose graph with odometry chain and loop constraints, initialised at the odometry.

    ``odometry_noise``: sigmas (d,) or per-increment covariances (N - 1, d, d), as
    ``odometry_constraints``.
    """
    constraints = odometry_constraints(odometry, odometry_noise) + loop_constraints(hypotheses)
    return PoseGraph(np.asarray(odometry, dtype=np.float64), tuple(constraints), stamps)


def spanning_tree_poses(n_nodes: int, constraints: Iterable[Constraint], origin: np.ndarray) -> np.ndarray:
    """An initial guess composed along a spanning tree of the constraints, for graphs without one.

    Breadth-first from node 0 (placed at ``origin``), taking at each node first the constraints to
    its neighbours in index order (the odometry chain, when it is complete), then the others in
    their order: the guess is the dead-reckoned odometry where there is odometry, and reaches the
    other nodes through loops. Priors are not used.

    Parameters
    ----------
    n_nodes : int
    constraints : iterable of Constraint
        Between nodes in ``[0, n_nodes)``.
    origin : ndarray, shape (3, 3) or (4, 4)
        Pose of node 0.

    Returns
    -------
    ndarray, shape (n_nodes, 3, 3) or (n_nodes, 4, 4)

    Raises
    ------
    ValueError
        When some node is not linked to node 0 by the constraints.
    """
    links: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(n_nodes)]
    for c in constraints:
        if c.kind != "prior":
            links[c.i].append((c.j, c.T_i_j))
            links[c.j].append((c.i, inverse(c.T_i_j)))
    for k, out in enumerate(links):  # stable: the chain neighbours k -/+ 1 first
        out.sort(key=lambda link, k=k: abs(link[0] - k) != 1)
    poses: list[np.ndarray | None] = [None] * n_nodes
    poses[0] = np.asarray(origin, dtype=np.float64)
    queue, head = [0], 0
    while head < len(queue):
        k = queue[head]
        head += 1
        for other, T in links[k]:
            if poses[other] is None:
                poses[other] = poses[k] @ T
                queue.append(other)
    missing = [k for k, T in enumerate(poses) if T is None]
    if missing:
        raise ValueError(f"nodes not linked to node 0 by any constraint: {missing[:10]}")
    return np.stack(poses)
