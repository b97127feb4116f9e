"""Topological map from optimised poses: places (groups of frames) linked by traversals and loops.

Rules
-----
All geometry is planar: x, y and the yaw of each pose ((N, 4, 4) poses are projected with
``se3_to_se2``); distances are Euclidean in x-y [m].

1. *Walk.* Frames are visited in order. A frame stays in the current place while it lies within
   ``place_radius`` of that place's anchor (the frame that founded it). Otherwise it joins the
   existing place whose anchor is nearest, if that is within ``place_radius`` (a revisit), or
   founds a new place.
2. *Loops.* An accepted loop ``(i, j)`` whose frames lie within ``place_radius`` of each other
   merges their places (union-find): it confirms a revisit the walk split, e.g. across a place
   boundary. A loop between frames farther apart (a constraint with a large offset) keeps the
   places and links them with a ``"loop"`` edge instead.
3. *Places* are numbered ``0, 1, ...`` in the order of their first frame. The representative is
   the member closest to the members' x-y centroid (lowest frame index on a tie); the place's
   ``x``, ``y``, ``theta`` are the representative's optimised pose.
4. *Edges.* Consecutive frames in different places add a traversal between them; accepted loops
   between different places add a loop. Most accepted loops join frames within ``place_radius``
   of each other and so merge into one place (rule 2) rather than add an edge: each place counts
   them in its ``loops`` attribute (the revisits confirmed there). Each edge stores
   ``traversals`` and ``loops`` counts;
   ``kind`` is ``"traversal"`` if it was ever traversed, else ``"loop"``, and ``count`` is the
   count of that kind.

Everything is deterministic: no randomness, ties broken by the lowest index.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np

from loopgraph.frontend.atomic import atomic_write
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2_params, se3_to_se2

__all__ = [
    "TopologicalMap",
    "build_topology",
    "topology_from_appearance",
    "write_graphml",
    "read_graphml",
    "planar_poses",
]

_NODE_KEYS = ("members", "representative", "x", "y", "theta")
_EDGE_KEYS = ("kind", "count", "traversals", "loops")


@dataclass(frozen=True)
class TopologicalMap:
    """Places and the links between them.

    Attributes
    ----------
    graph : networkx.Graph
        Nodes are place ids ``0 .. P-1`` with attributes ``members`` (tuple of frame indices,
        ascending), ``representative`` (frame index), ``x``, ``y`` [m] and ``theta`` [rad] (the
        representative's optimised pose) and ``loops`` (accepted loops with both frames in it).
        Edges carry ``kind`` (``"traversal"`` or ``"loop"``),
        ``count``, ``traversals`` and ``loops``. ``graph.graph["place_radius"]`` [m] records the
        radius used.
    place_of : ndarray, shape (N,), int
        Place id of each frame.
    """

    graph: nx.Graph
    place_of: np.ndarray

    def __post_init__(self) -> None:
        place_of = np.asarray(self.place_of)
        if place_of.ndim != 1 or (place_of.size and not np.issubdtype(place_of.dtype, np.integer)):
            raise ValueError(f"place_of must be a 1-D integer array, got {place_of.dtype} {place_of.shape}")
        place_of = place_of.astype(np.int64)
        if place_of.size and not set(np.unique(place_of).tolist()) <= set(self.graph.nodes):
            raise ValueError("place_of refers to places that are not nodes of the graph")
        place_of.setflags(write=False)
        object.__setattr__(self, "place_of", place_of)


def planar_poses(poses: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of (N, 3, 3) or (N, 4, 4) poses, shape (N, 3) [m, m, rad]."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] not in ((3, 3), (4, 4)):
        raise ValueError(f"poses must be (N, 3, 3) or (N, 4, 4), got {poses.shape}")
    return se2_params(poses if poses.shape[1] == 3 else se3_to_se2(poses)).reshape(len(poses), 3)


def _walk(xy: np.ndarray, radius: float) -> np.ndarray:
    """Place label of each frame from the proximity walk (rule 1), shape (N,)."""
    labels = np.empty(len(xy), dtype=np.int64)
    anchors: list[int] = []
    current = -1
    for k, p in enumerate(xy):
        if current >= 0 and np.linalg.norm(p - xy[anchors[current]]) <= radius:
            labels[k] = current
            continue
        distances = np.linalg.norm(xy[anchors] - p, axis=1) if anchors else np.empty(0)
        if distances.size and distances.min() <= radius:
            current = int(np.argmin(distances))
        else:
            anchors.append(k)
            current = len(anchors) - 1
        labels[k] = current
    return labels


def _find(parent: list[int], a: int) -> int:
    while parent[a] != a:
        parent[a] = parent[parent[a]]  # path halving
        a = parent[a]
    return a


def _merge_by_loops(
    labels: np.ndarray, loops: Sequence[tuple[int, int]], xy: np.ndarray, radius: float
) -> np.ndarray:
    """Union the places of accepted loops whose frames are within ``radius`` (rule 2)."""
    parent = list(range(int(labels.max()) + 1 if labels.size else 0))
    for i, j in loops:
        if np.linalg.norm(xy[i] - xy[j]) <= radius:
            a, b = _find(parent, int(labels[i])), _find(parent, int(labels[j]))
            parent[max(a, b)] = min(a, b)
    roots = np.array([_find(parent, int(label)) for label in labels], dtype=np.int64)
    # renumber by first frame: np.unique's first-occurrence indices give that order
    _, first, inverse = np.unique(roots, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[inverse].astype(np.int64)


def _representative(members: np.ndarray, xy: np.ndarray) -> int:
    """The member frame closest to the members' x-y centroid (rule 3)."""
    pts = xy[members]
    return int(members[np.argmin(np.linalg.norm(pts - pts.mean(axis=0), axis=1))])


def _check_loops(loops: Sequence[tuple[int, int]], n: int) -> list[tuple[int, int]]:
    checked = []
    for pair in loops:
        i, j = (int(v) for v in pair)
        if not (0 <= i < n and 0 <= j < n):
            raise ValueError(f"loop ({i}, {j}) refers to a frame outside [0, {n})")
        checked.append((i, j))
    return checked


def build_topology(
    poses: np.ndarray, accepted_loops: Sequence[tuple[int, int]], place_radius: float = 1.5
) -> TopologicalMap:
    """Group frames into places and link them (see the module docstring for the rules).

    Parameters
    ----------
    poses : ndarray, shape (N, 3, 3) or (N, 4, 4)
        Optimised ``T_world_frame``.
    accepted_loops : sequence of (int, int)
        Frame index pairs of the loop constraints the solver kept.
    place_radius : float
        Radius of a place [m].

    Returns
    -------
    TopologicalMap
    """
    if not place_radius > 0.0:
        raise ValueError(f"place_radius must be positive, got {place_radius}")
    planar = planar_poses(poses)
    xy = planar[:, :2]
    loops = _check_loops(accepted_loops, len(planar))
    place_of = _merge_by_loops(_walk(xy, place_radius), loops, xy, place_radius)
    graph = nx.Graph(place_radius=float(place_radius))
    closed_in = np.zeros(int(place_of.max()) + 1 if place_of.size else 0, dtype=np.int64)
    for i, j in loops:
        if place_of[i] == place_of[j]:
            closed_in[place_of[i]] += 1
    for place in range(len(closed_in)):
        members = np.flatnonzero(place_of == place)
        rep = _representative(members, xy)
        x, y, theta = (float(v) for v in planar[rep])
        members_t = tuple(int(m) for m in members)
        graph.add_node(
            place, members=members_t, representative=rep, x=x, y=y, theta=theta, loops=int(closed_in[place])
        )
    counts: dict[tuple[int, int], list[int]] = {}
    for a, b in zip(place_of[:-1], place_of[1:], strict=True):
        if a != b:
            counts.setdefault((min(a, b), max(a, b)), [0, 0])[0] += 1
    for i, j in loops:
        a, b = place_of[i], place_of[j]
        if a != b:
            counts.setdefault((min(a, b), max(a, b)), [0, 0])[1] += 1
    for (a, b), (traversals, n_loops) in sorted(counts.items()):
        kind = "traversal" if traversals else "loop"
        graph.add_edge(
            int(a), int(b), kind=kind, count=traversals or n_loops, traversals=traversals, loops=n_loops
        )
    return TopologicalMap(graph, place_of)


def topology_from_appearance(snapshot, poses: np.ndarray | None = None) -> TopologicalMap:
    """The topological map a method built from appearance (``frontend.appearance_map.MapSnapshot``).

    Nodes and edges are the method's (Payá et al.'s incremental map), not the proximity rules
    above: each node is a place with its member frames and representative (eq. 2), each edge a
    ``"traversal"`` counted by the moves between its two nodes, and ``loops`` counts the images
    that joined the node by a loop closure (step 3).

    Parameters
    ----------
    snapshot : MapSnapshot
        Members, representatives, edges and loop counts in frame indices (members partition the
        frames ``0 .. N-1``).
    poses : ndarray, shape (N, 3, 3) or (N, 4, 4), optional
        ``T_world_frame`` of every frame: a place's ``x``, ``y``, ``theta`` are its
        representative's. Without poses (an appearance-only run) they are a drawing layout, not
        metres: the nodes on a circle in the order they were founded, about a unit apart, so the
        first traversal runs round it and the loops cut across (``theta = 0``; linear time, where
        a force layout took 16 s for Lip6's thousand nodes); ``graph.graph["coordinates"]`` says
        ``"layout"`` instead of ``"poses"``.
    """
    n_frames = sum(len(m) for m in snapshot.members)
    place_of = np.empty(n_frames, dtype=np.int64)
    for node, members in enumerate(snapshot.members):
        place_of[list(members)] = node
    graph = nx.Graph(coordinates="poses" if poses is not None else "layout")
    for node, (members, rep) in enumerate(zip(snapshot.members, snapshot.representatives, strict=True)):
        graph.add_node(node, members=tuple(int(m) for m in members), representative=int(rep),
                       loops=int(snapshot.loops[node]))  # fmt: skip
    for (a, b), count in snapshot.edges.items():
        graph.add_edge(int(a), int(b), kind="traversal", count=int(count), traversals=int(count), loops=0)
    if poses is not None:
        planar = planar_poses(poses)
        coordinates = {node: planar[rep] for node, rep in enumerate(snapshot.representatives)}
    else:
        count = graph.number_of_nodes()
        angle = 2.0 * np.pi * np.arange(count) / max(count, 1)
        radius = count / (2.0 * np.pi)
        coordinates = {node: (radius * np.cos(a), radius * np.sin(a), 0.0) for node, a in enumerate(angle)}
    for node, (x, y, theta) in coordinates.items():
        graph.nodes[node].update(x=float(x), y=float(y), theta=float(theta))
    return TopologicalMap(graph, place_of)


def write_graphml(topology: TopologicalMap, path: str | Path) -> None:
    """Write the map as GraphML, atomically; ``members`` becomes a comma-separated string."""
    out = nx.Graph(**topology.graph.graph)
    for node, data in topology.graph.nodes(data=True):
        out.add_node(int(node), **{**data, "members": ",".join(str(m) for m in data["members"])})
    out.add_edges_from(topology.graph.edges(data=True))
    with atomic_write(path, "wb") as handle:
        nx.write_graphml(out, handle)


def _parse_members(text: str, path: Path, node: int) -> tuple[int, ...]:
    try:
        return tuple(int(m) for m in text.split(",")) if text else ()
    except ValueError:
        raise DataError(path, f"place {node}: members {text!r} are not comma-separated ints") from None


def read_graphml(path: str | Path) -> TopologicalMap:
    """Read a map written by :func:`write_graphml`.

    Raises
    ------
    DataError
        Unreadable or malformed XML, missing attributes, or members that do not partition the
        frames ``0 .. N-1``.
    """
    path = Path(path)
    try:
        raw = nx.read_graphml(path, node_type=int)
    except (OSError, ET.ParseError, nx.NetworkXError, ValueError) as exc:
        raise DataError(path, f"cannot read GraphML: {exc}") from None
    # networkx adds the GraphML default-attribute tables to the graph's attributes
    graph = nx.Graph(**{k: v for k, v in raw.graph.items() if k not in ("node_default", "edge_default")})
    for node, data in sorted(raw.nodes(data=True)):
        missing = [k for k in _NODE_KEYS if k not in data]
        if missing:
            raise DataError(path, f"place {node} lacks {', '.join(missing)}")
        graph.add_node(node, **{**data, "members": _parse_members(data["members"], path, node)})
    for a, b, data in raw.edges(data=True):
        missing = [k for k in _EDGE_KEYS if k not in data]
        if missing:
            raise DataError(path, f"edge {a}-{b} lacks {', '.join(missing)}")
        graph.add_edge(a, b, **data)
    frames = sorted(m for _, members in graph.nodes(data="members") for m in members)
    if frames != list(range(len(frames))):
        raise DataError(path, "place members do not partition the frames 0 .. N-1")
    place_of = np.empty(len(frames), dtype=np.int64)
    for node, members in graph.nodes(data="members"):
        place_of[list(members)] = node
    return TopologicalMap(graph, place_of)
