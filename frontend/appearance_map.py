"""The incremental topological map of Payá et al. (seed 003), built from appearance alone.

Each node is an area of similar appearance holding one or more images; edges join nodes the
robot moved between. Similarity of two images is eq. 1, ``S(i, j) = 1 / D(i, j)`` with ``D`` the
Euclidean distance of their descriptors. A node's representative is eq. 2, the member whose
least similar fellow member is most similar, ``R = argmax_i min_{j != i} S(i, j)`` (equivalently
``argmin_i max_j D(i, j)``; a node of one image is represented by it; ties: the earliest image).

Insertion of image K with descriptor ``d_K`` (the paper's four steps, ``Th_min`` =
``min_similarity``):

1. if ``S(K, R_current) > Th_min``, K joins the current node;
2. else the neighbour of the current node with the highest ``S(K, R_nei)`` is taken if it passes
   the threshold;
3. else the most similar of all other nodes is taken if it passes: a **loop closure** (K joins a
   node that is neither the current one nor a neighbour);
4. else K founds a new node, linked to the current one.

The joined (or new) node becomes the current one and its representative is recomputed. Not in
the paper's text, and why: when step 3 moves the robot to another node, that node is also linked
to the one it left (the robot travelled between them, so they are connected; it also makes the
next images of a revisit continue along the old nodes through step 2). Each node records the
frame where the robot's present visit to it began (``visit_start``), so that a caller can tell
an image joining a node seen on an *earlier* visit from one joining the node it is standing in.

The representative update is O(m) per joined image: each member keeps its largest distance to the
others, so only the new image's distances to the node's members are needed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["INSERTION_STEPS", "AppearanceMap", "Insertion", "MapNode", "MapSnapshot"]

INSERTION_STEPS = {1: "current", 2: "neighbour", 3: "other", 4: "new"}


@dataclass
class MapNode:
    """One node of the map (mutable while the map grows).

    Attributes
    ----------
    members : list of int
        Slots (insertion order) of its images.
    farthest : list of float
        Per member, its largest descriptor distance to another member (0 for a lone member).
    representative : int
        Slot of the representative image (eq. 2).
    visit_start : int
        Slot of the image that began the robot's present (or last) visit to this node.
    """

    members: list[int] = field(default_factory=list)
    farthest: list[float] = field(default_factory=list)
    representative: int = -1
    visit_start: int = -1


@dataclass(frozen=True)
class Insertion:
    """Where one image went.

    Attributes
    ----------
    slot : int
        The image's slot (its insertion order, from 0).
    node : int
        The node it joined or founded.
    step : int
        The insertion step (1-4, ``INSERTION_STEPS``); step 3 is a loop closure.
    previous : int
        The current node before the insertion (-1 for the first image).
    similarity : float
        ``S`` to the joined node's representative before the update (inf for a distance of 0;
        0 when a new node was founded).
    """

    slot: int
    node: int
    step: int
    previous: int
    similarity: float


@dataclass(frozen=True)
class MapSnapshot:
    """The map as plain data, in frame indices (what the back end's topology is built from).

    Attributes
    ----------
    members : tuple of tuple of int
        Frame indices of each node's images, ascending.
    representatives : tuple of int
        Frame index of each node's representative (eq. 2).
    edges : dict of (int, int) to int
        ``(a, b)``, ``a < b``: how many times the robot moved between the two nodes.
    loops : tuple of int
        Per node, how many images joined it by step 3 (loop closures into it).
    """

    members: tuple[tuple[int, ...], ...]
    representatives: tuple[int, ...]
    edges: dict[tuple[int, int], int]
    loops: tuple[int, ...]


def _similarity(distance: float) -> float:
    return float("inf") if distance <= 0.0 else 1.0 / distance


class AppearanceMap:
    """The growing map; ``insert`` adds one image given its distances to every earlier image.

    Parameters
    ----------
    min_similarity : float
        ``Th_min`` of the paper [1 / descriptor-distance units]; an image joins a node when its
        similarity to the node's representative exceeds it.
    """

    def __init__(self, min_similarity: float) -> None:
        if not min_similarity > 0:
            raise ValueError(f"min_similarity must be positive, got {min_similarity}")
        self.min_similarity = float(min_similarity)
        self.nodes: list[MapNode] = []
        self.node_of: list[int] = []  # node of each slot
        self.edges: dict[tuple[int, int], int] = {}  # (a, b), a < b: transitions between the two
        self._adjacent: list[set[int]] = []
        self.loops: list[int] = []  # step-3 joins per node
        self.current = -1

    def neighbours(self, node: int) -> list[int]:
        """Nodes linked to ``node``, ascending."""
        return sorted(self._adjacent[node])

    def _best(self, candidates: list[int], distances: np.ndarray) -> tuple[int, float]:
        """(node, S) of the candidate whose representative is most similar; (-1, 0) if none."""
        if not candidates:
            return -1, 0.0
        d = distances[[self.nodes[n].representative for n in candidates]]
        k = int(np.argmin(d))  # first of the ties: the lowest node id
        return candidates[k], _similarity(float(d[k]))

    def insert(self, distances: np.ndarray) -> Insertion:
        """Insert the next image.

        Parameters
        ----------
        distances : ndarray, shape (K,)
            Eq. 1 distance of the new image to every earlier image, in slot order.

        Returns
        -------
        Insertion
        """
        slot = len(self.node_of)
        distances = np.asarray(distances, dtype=np.float64)
        if distances.shape != (slot,):
            raise ValueError(
                f"image {slot} needs distances to the {slot} earlier images, got {distances.shape}"
            )
        previous, threshold = self.current, self.min_similarity
        step, node, similarity = 4, -1, 0.0
        if previous >= 0:
            s = _similarity(float(distances[self.nodes[previous].representative]))
            if s > threshold:
                step, node, similarity = 1, previous, s
            else:
                near = self.neighbours(previous)
                best, s = self._best(near, distances)
                if s > threshold:
                    step, node, similarity = 2, best, s
                else:
                    others = [n for n in range(len(self.nodes)) if n != previous and n not in near]
                    best, s = self._best(others, distances)
                    if s > threshold:
                        step, node, similarity = 3, best, s
        if step == 4:
            node = len(self.nodes)
            self.nodes.append(MapNode())
            self._adjacent.append(set())
            self.loops.append(0)
        elif step == 3:
            self.loops[node] += 1
        self._join(node, slot, distances)
        if previous >= 0 and node != previous:
            key = (min(previous, node), max(previous, node))
            self.edges[key] = self.edges.get(key, 0) + 1
            self._adjacent[previous].add(node)
            self._adjacent[node].add(previous)
            self.nodes[node].visit_start = slot
        elif previous < 0:
            self.nodes[node].visit_start = slot
        self.current = node
        return Insertion(slot, node, step, previous, similarity)

    def _join(self, node: int, slot: int, distances: np.ndarray) -> None:
        """Add ``slot`` to ``node`` and recompute its representative (eq. 2)."""
        entry = self.nodes[node]
        to_members = distances[entry.members] if entry.members else np.empty(0)
        for k, d in enumerate(to_members):
            entry.farthest[k] = max(entry.farthest[k], float(d))
        entry.members.append(slot)
        entry.farthest.append(float(to_members.max()) if len(to_members) else 0.0)
        entry.representative = entry.members[int(np.argmin(entry.farthest))]
        self.node_of.append(node)

    def earlier_visit_members(self, node: int) -> list[int]:
        """Members of ``node`` inserted before the robot's present visit to it began."""
        entry = self.nodes[node]
        return [m for m in entry.members if m < entry.visit_start]

    def snapshot(self, frame_of: np.ndarray | None = None) -> MapSnapshot:
        """The map as plain data; ``frame_of[slot]`` is each slot's frame index (default: the slot)."""
        frames = np.arange(len(self.node_of)) if frame_of is None else np.asarray(frame_of)
        return MapSnapshot(
            members=tuple(tuple(int(frames[m]) for m in node.members) for node in self.nodes),
            representatives=tuple(int(frames[node.representative]) for node in self.nodes),
            edges=dict(sorted(self.edges.items())),
            loops=tuple(self.loops),
        )
