"""A ground-truth square walk shared by the back-end tests."""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.geometry import se2


def square_truth(n: int, side: float = 10.0) -> np.ndarray:
    """(n, 3, 3) poses walking a square counter-clockwise in 1 m steps from the origin."""
    d = np.arange(n, dtype=float) % (4 * side)
    leg = (d // side).astype(int)
    corners = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    heading = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    xy = corners[leg] + heading[leg] * (d - leg * side)[:, None]
    return se2(xy[:, 0], xy[:, 1], leg * np.pi / 2)
