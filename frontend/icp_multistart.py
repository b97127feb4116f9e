"""The best of several ICP starts (``frontend.scan_matching``): a revisit seen from another heading
needs a start near its rotation, and one start converges only within about 15 deg and 1 m."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from loopgraph.frontend.geometry import se2
from loopgraph.frontend.scan_geometry import IcpTarget, icp_target
from loopgraph.frontend.scan_matching import IcpResult, icp_2d_targets

__all__ = ["icp_2d_multistart", "icp_2d_multistart_targets"]


def icp_2d_multistart(
    source: np.ndarray,
    target: np.ndarray,
    start_angles: Sequence[float],
    *,
    target_tree: cKDTree | None = None,
    target_normals: tuple[np.ndarray, np.ndarray] | None = None,
    **options,
) -> IcpResult:
    """Best of ``icp_2d`` runs started at the rotations ``start_angles`` (zero translation).

    ICP from one start converges only within about 15 deg and 1 m; a revisit seen from a
    different heading needs a start near its rotation. The result kept is the converged run with
    the largest inlier fraction (then the smallest RMSE); when none converged, the first run.

    Parameters
    ----------
    source, target : ndarray, shape (P, 2) and (Q, 2)
        Scan end points in their own frames [m].
    start_angles : sequence of float
        Initial rotations of ``T_target_source`` [rad]; at least one.
    target_tree, target_normals
        As for ``icp_2d``; computed once for every start when not given.
    **options
        Passed to ``icp_2d``.
    """
    targets = [icp_target(target, target_tree, target_normals)]
    return icp_2d_multistart_targets(source, targets, start_angles, **options)[0]


def icp_2d_multistart_targets(
    source: np.ndarray,
    targets: Sequence[IcpTarget],
    start_angles: Sequence[float],
    **options,
) -> list[IcpResult]:
    """``icp_2d_multistart`` of one source onto each of several targets, all in one batch.

    Parameters
    ----------
    source : ndarray, shape (P, 2)
        Scan end points in the source frame [m].
    targets : sequence of (points (Q, 2), cKDTree, (normals (Q, 2), valid (Q,)))
        As for ``icp_2d_targets``.
    start_angles : sequence of float
        Initial rotations of ``T_target_source`` [rad]; at least one.
    **options
        Passed to ``icp_2d_targets``.

    Returns
    -------
    list of IcpResult
        Per target, in order, the result ``icp_2d_multistart`` keeps (bit-identical to it).
    """
    if len(start_angles) == 0:
        raise ValueError("icp_2d_multistart needs at least one start angle")
    starts = se2(0.0, 0.0, np.asarray(start_angles, dtype=np.float64)).reshape(-1, 3, 3)
    S = len(starts)
    results = icp_2d_targets(
        source,
        targets,
        np.tile(starts, (len(targets), 1, 1)),
        np.repeat(np.arange(len(targets)), S),
        **options,
    )
    return [_best_start(results[j * S : (j + 1) * S]) for j in range(len(targets))]


def _best_start(results: list[IcpResult]) -> IcpResult:
    """The converged result with the most inliers (then the smallest RMSE); else the first."""
    converged = [r for r in results if r.converged]
    if not converged:
        return results[0]
    return max(converged, key=lambda r: (r.inlier_fraction, -r.rmse))
