"""Wrong loop closures (outliers) added to a pose graph for benchmarks, after the evaluation
scheme that Suenderhauf & Protzel describe for switchable constraints (ICRA 2012; "Switchable
constraints vs. max-mixture models vs. RRR", ICRA 2013). Written from that description, not from their code.

Kinds (``OUTLIER_KINDS``)
-------------------------
``"random"``
    Each wrong loop joins two poses drawn uniformly from the whole graph.
``"local"``
    Each wrong loop joins a random pose ``i`` to a pose ``j`` at most ``local_window`` (20)
    indices away: a wrong loop where odometry alone cannot expose it.
``"grouped"``
    Groups of ``group_size`` (10) wrong loops ``(i + k, j + k)``, ``k = 0 .. group_size - 1``,
    at random ``i, j``, all with one measurement: mutually consistent outliers, as a front end
    produces when it confuses a whole stretch of two look-alike corridors.

Every wrong loop is at least two indices apart (never an odometry pair). Its measured relative
pose is a look-alike: translation uniform in ``[-1, 1]`` m per axis, heading uniform in
``[-pi, pi)`` (SE(3): a uniformly random rotation). Its information is the element-wise median
information of the graph's loops (of its odometry when it has no loops), so an outlier states
the same confidence as a correct loop. Source ``"outlier"``, belief 1.
"""

from __future__ import annotations

import numpy as np

from loopgraph.backend.pose_graph import Constraint, PoseGraph
from loopgraph.frontend.geometry import quat_to_rotation, se2, se3

__all__ = ["OUTLIER_KINDS", "add_outliers"]

OUTLIER_KINDS = ("random", "local", "grouped")


def _measurement(rng: np.random.Generator, dim: int) -> np.ndarray:
    """A look-alike relative pose: (3, 3) for dim 3, (4, 4) for dim 6."""
    t = rng.uniform(-1.0, 1.0, size=3)
    if dim == 3:
        return se2(t[0], t[1], rng.uniform(-np.pi, np.pi))
    q = rng.normal(size=4)  # a normalised Gaussian 4-vector is a uniform rotation
    return se3(quat_to_rotation(q / np.linalg.norm(q)), t)


def _information(graph: PoseGraph) -> np.ndarray:
    pool = graph.loops or tuple(c for c in graph.constraints if c.kind == "odometry")
    if not pool:
        raise ValueError("cannot plant outliers in a graph without odometry or loop constraints")
    return np.median(np.stack([c.information for c in pool]), axis=0)


def _pairs(rng: np.random.Generator, n_nodes: int, count: int, kind: str, window: int, group: int):
    """Node pairs (i, j) and a group id per wrong loop, shape (count, 2) and (count,)."""
    pairs, groups = [], []
    while len(pairs) < count:
        if kind == "local":
            i = int(rng.integers(0, n_nodes))
            j = i + int(rng.choice([-1, 1])) * int(rng.integers(2, window + 1))
            if 0 <= j < n_nodes:
                pairs.append((i, j))
                groups.append(len(groups))
            continue
        span = group if kind == "grouped" else 1
        i, j = (int(x) for x in rng.integers(0, n_nodes - span + 1, size=2))
        if abs(i - j) < 2:
            continue
        size = min(span, count - len(pairs))
        gid = len(set(groups))
        pairs.extend((i + k, j + k) for k in range(size))
        groups.extend([gid] * size)
    return np.array(pairs, dtype=int).reshape(-1, 2), np.array(groups, dtype=int)


def add_outliers(
    graph: PoseGraph,
    count: int,
    kind: str = "random",
    seed: int = 0,
    *,
    group_size: int = 10,
    local_window: int = 20,
) -> tuple[PoseGraph, np.ndarray]:
    """Append ``count`` wrong loop closures to a graph.

    Parameters
    ----------
    graph : PoseGraph
        At least ``max(3, group_size + 2)`` nodes.
    count : int
        Number of wrong loops, >= 0.
    kind : str
        One of ``OUTLIER_KINDS``.
    seed : int
        Seed of ``numpy.random.default_rng``: the same seed gives the same outliers.
    group_size, local_window : int
        Loops per group (``"grouped"``); largest index distance (``"local"``, >= 2).

    Returns
    -------
    graph : PoseGraph
        The input's constraints followed by the wrong loops.
    is_outlier : ndarray, shape (L,), bool
        Per loop of the returned graph (``graph.loops`` order): True for a planted one.
    """
    if kind not in OUTLIER_KINDS:
        raise ValueError(f"outlier kind must be one of {OUTLIER_KINDS}, got {kind!r}")
    if count < 0 or group_size < 1 or local_window < 2:
        raise ValueError(
            f"need count >= 0, group_size >= 1, local_window >= 2; got {count}, {group_size}, {local_window}"
        )
    if len(graph) < max(3, group_size + 2):
        raise ValueError(f"graph of {len(graph)} nodes is too small to plant outliers")
    rng = np.random.default_rng(seed)
    info = _information(graph)
    pairs, groups = _pairs(rng, len(graph), count, kind, local_window, group_size)
    measured = {g: _measurement(rng, graph.dim) for g in np.unique(groups)}
    planted = [
        Constraint(int(i), int(j), measured[g], info, "loop", "outlier", 1.0)
        for (i, j), g in zip(pairs, groups, strict=True)
    ]
    is_outlier = np.concatenate([np.zeros(len(graph.loops), dtype=bool), np.ones(len(planted), dtype=bool)])
    return graph.with_constraints(list(graph.constraints) + planted), is_outlier
