"""A line driven twice, and appearance loops on it: the hand-made world of the DS filter's cycle tests."""

import numpy as np

from loopgraph.frontend.types import LoopHypothesis


def retraced_line(spacing: float = 0.3, frames: int = 60) -> np.ndarray:
    """Odometry (2 frames, 3, 3): ``frames`` frames along x, then the same line driven again."""
    poses = np.tile(np.eye(3), (2 * frames, 1, 1))
    poses[:, 0, 2] = np.tile(np.arange(frames) * spacing, 2)
    return poses


def identity_loop(query: int, match: int, score: float = 0.99) -> LoopHypothesis:
    """An appearance loop: "same place, same heading", the identity relative pose."""
    return LoopHypothesis(query, match, score, "test", T_match_query=np.eye(3))
