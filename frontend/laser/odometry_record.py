"""The odometry of every stored scan, and the odometry checks of ``laser-bayes`` on it.

Per scan (a *slot*, in arrival order): its planar odometry pose (None when the frame had none),
the path driven up to it [m], and the running path moments of the heading-bias correction
(``verification.heading_bias_moments``). The checks between two slots are those of
``frontend.laser.verification`` (odometry gate, its exact prefilter, the cycle test) with the
slots' poses, path lengths and heading-bias levers filled in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from loopgraph.frontend.laser.config import LaserBayesConfig
from loopgraph.frontend.laser.verification import (
    cycle_chi2,
    heading_bias_levers,
    heading_bias_moments,
    odometry_chi2,
    odometry_excludes,
)

__all__ = ["OdometryRecord", "odometry_gate"]


def odometry_gate(config: LaserBayesConfig) -> float:
    """Chi-square bound (3 DoF) of the odometry gate; inf when the gate is off."""
    return float(chi2.ppf(config.odometry_gate, 3)) if config.odometry_gate > 0 else np.inf


@dataclass
class OdometryRecord:
    """Odometry poses, path lengths and path moments of the stored scans, in slot order.

    Attributes
    ----------
    config : LaserBayesConfig
        The gate's and the cycle test's parameters.
    poses : list of ndarray (3, 3) or None
        ``T_odom_body`` of each slot.
    path : list of float
        Distance driven up to each slot [m].
    moments : list of ndarray (2, 2)
        ``heading_bias_moments`` up to each slot.
    gate : float
        ``odometry_gate(config)``, computed once.
    """

    config: LaserBayesConfig
    poses: list = field(default_factory=list)
    path: list = field(default_factory=list)
    moments: list = field(default_factory=list)
    gate: float = field(init=False)

    def __post_init__(self) -> None:
        self.gate = odometry_gate(self.config)

    def add(self, pose: np.ndarray | None, moved: np.ndarray, travel: float) -> None:
        """Store the next slot: its pose (None without odometry), its step (2,) [m] and length [m]."""
        self.poses.append(pose)
        self.path.append((self.path[-1] if self.path else 0.0) + travel)
        moments = self.moments[-1] if self.moments else np.zeros((2, 2))
        self.moments.append(heading_bias_moments(moments, self.path[-1] - travel, moved, travel))

    def path_between(self, slot_query: int, slot_match: int) -> float:
        """Distance driven from the match to the query [m] (signed: positive when the query is later)."""
        return float(self.path[slot_query] - self.path[slot_match])

    def _levers(self, slot_query: int, slot_match: int) -> np.ndarray:
        """``verification.heading_bias_levers`` from the match to the (later) query, (2, 2)."""
        return heading_bias_levers(
            self.poses[slot_match],
            self.poses[slot_query],
            self.path[slot_match],
            self.moments[slot_match],
            self.moments[slot_query],
        )

    def chi2(self, slot_query: int, slot_match: int, T_match_query: np.ndarray) -> float:
        """``verification.odometry_chi2`` between two slots; NaN when one has no odometry."""
        odo_q, odo_m = self.poses[slot_query], self.poses[slot_match]
        if odo_q is None or odo_m is None:
            return float("nan")
        path, levers = abs(self.path_between(slot_query, slot_match)), self._levers(slot_query, slot_match)
        return odometry_chi2(odo_q, odo_m, path, T_match_query, self.config, levers)

    def excludes(self, slot_query: int, slots) -> np.ndarray:
        """``verification.odometry_excludes`` at ``gate`` of the query against each of ``slots``.

        One vectorised check for all (bit for bit each pair's own); False for a slot without
        odometry (all False when the query has none). Returns ndarray of bool, shape (N,).
        """
        slots = np.asarray(slots, dtype=int).reshape(-1)
        out = np.zeros(len(slots), dtype=bool)
        odo_q = self.poses[slot_query]
        known = np.array([self.poses[s] is not None for s in slots.tolist()], dtype=bool)
        if odo_q is None or not known.any() or not np.isfinite(self.gate):
            return out
        slots = slots[known].tolist()
        poses = np.stack([self.poses[s] for s in slots])
        path_match = np.array([self.path[s] for s in slots])
        moments = np.stack([self.moments[s] for s in slots])
        levers = heading_bias_levers(poses, odo_q, path_match, moments, self.moments[slot_query])
        path = np.abs(np.array([self.path[slot_query] - self.path[s] for s in slots]))
        out[known] = odometry_excludes(odo_q, poses, path, self.config, self.gate, levers)
        return out

    def cycle_chi2(self, first: tuple[int, int, np.ndarray], second: tuple[int, int, np.ndarray]) -> float:
        """``verification.cycle_chi2`` of two matches ``(query slot, match slot, T_match_query)``."""
        return cycle_chi2(first, second, self.poses, self.path, self.config.consistency_sigma)
