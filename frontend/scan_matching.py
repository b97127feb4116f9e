"""2D point-to-line ICP between laser scans: relative pose, its information and a fitness check.

Written here rather than taken from a library: the well-kept ICP implementations (Open3D,
KISS-ICP, libpointmatcher) are 3-D, bring large binary dependencies for what is ~100 lines with
a nearest-neighbour index, and none returns the 2-D information matrix in the back end's
tangent convention. Point-to-line (Censi's PLICP objective, solved by Gauss-Newton on the
linearised error) converges in far fewer iterations than point-to-point on the piecewise-planar
indoor scans of the CARMEN logs.

Conventions: ``T_target_source`` maps source points into the target frame (for a loop,
``T_match_query`` with the query scan as source). Information is in GTSAM's Pose2 tangent
``(x, y, theta)`` with the perturbation on the right, ``T exp(xi)``, as the back end expects.
What ICP aligns onto (end points, line normals, the target triple) is ``frontend.scan_geometry``;
its correspondence search, exactly what ``cKDTree.query`` with a distance bound answers, is
``frontend.nearest_grid``; the best of several starts is ``frontend.icp_multistart``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from loopgraph.frontend.nearest_grid import NearestGrid, grid, query_stacked, stack
from loopgraph.frontend.scan_geometry import IcpTarget, icp_target

__all__ = ["IcpResult", "icp_2d", "icp_2d_batch", "icp_2d_targets"]


@dataclass(frozen=True)
class IcpResult:
    """What one ICP run found.

    Attributes
    ----------
    T_target_source : ndarray, shape (3, 3)
        Source pose in the target frame.
    information : ndarray, shape (3, 3)
        Inverse covariance of ``T_target_source`` in right tangent coordinates (x, y, theta)
        [1/m^2, 1/(m rad), 1/rad^2]: ``J^T J / sigma^2`` of the inlier residuals at the solution.
    inlier_fraction : float
        Fraction of source points whose point-to-line residual (point-to-point distance where
        the target is not line-like) is within ``inlier_distance``.
    rmse : float
        RMS point-to-line residual of the inliers [m].
    converged : bool
        The update fell below the tolerance before the iteration limit with enough matches.
    iterations : int
    """

    T_target_source: np.ndarray
    information: np.ndarray
    inlier_fraction: float
    rmse: float
    converged: bool
    iterations: int


def _right_jacobian(T: np.ndarray, source: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """d residual / d xi for ``T exp(xi)``: rows ``[n^T R, n^T R J p]``, shape (P, 3)."""
    R = T[:2, :2]
    nR = normals @ R  # (P, 2) rows n^T R
    Jp = np.stack([-source[:, 1], source[:, 0]], axis=1)
    return np.concatenate([nR, np.einsum("pi,pi->p", nR, Jp)[:, None]], axis=1)


def icp_2d(
    source: np.ndarray,
    target: np.ndarray,
    T_init: np.ndarray | None = None,
    *,
    max_iterations: int = 30,
    initial_gate: float = 2.0,
    final_gate: float = 0.3,
    inlier_distance: float = 0.1,
    tolerance: float = 1e-4,
    min_matches: int = 20,
    target_tree: cKDTree | None = None,
    target_normals: tuple[np.ndarray, np.ndarray] | None = None,
) -> IcpResult:
    """Align ``source`` to ``target`` by point-to-line ICP.

    Parameters
    ----------
    source, target : ndarray, shape (P, 2) and (Q, 2)
        Scan end points in their own frames [m].
    T_init : ndarray, shape (3, 3), optional
        Initial ``T_target_source``; identity by default.
    max_iterations : int
    initial_gate, final_gate : float
        Largest point-to-point correspondence distance, shrinking geometrically from the first to
        the second over the first half of the iterations [m].
    inlier_distance : float
        Point-to-line residual counted as an inlier [m].
    tolerance : float
        Convergence threshold on the norm of the update [m, rad].
    min_matches : int
        Fewer correspondences than this is a failure (not converged).
    target_tree : cKDTree, optional
        Prebuilt tree over ``target`` (for its normals when they are not given, and for the exact
        ties of its ``NearestGrid``).
    target_normals : (ndarray (Q, 2), ndarray (Q,) bool), optional
        Prebuilt ``line_normals(target, target_tree)``.

    Returns
    -------
    IcpResult
    """
    T = np.eye(3) if T_init is None else np.asarray(T_init, dtype=np.float64)
    return icp_2d_batch(
        source,
        target,
        T[None],
        max_iterations=max_iterations,
        initial_gate=initial_gate,
        final_gate=final_gate,
        inlier_distance=inlier_distance,
        tolerance=tolerance,
        min_matches=min_matches,
        target_tree=target_tree,
        target_normals=target_normals,
    )[0]


_DAMPING = 1e-9 * np.eye(3)  # keeps a degenerate normal-equation matrix invertible


def _se2_stack(xi: np.ndarray) -> np.ndarray:
    """``se2(x, y, theta)`` of the rows of ``xi``, shape (K, 3) -> (K, 3, 3), without broadcasting."""
    c, s = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    T = np.zeros((len(xi), 3, 3))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 2] = c, -s, xi[:, 0]
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2] = s, c, xi[:, 1]
    T[:, 2, 2] = 1.0
    return T


def _sorted_median(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Median of the first ``counts[k]`` entries of each row of a row-sorted array, shape (K,)."""
    rows = np.arange(len(counts))
    return 0.5 * (values[rows, counts // 2] + values[rows, (counts - 1) // 2])


def _duplicates(T: np.ndarray, close: np.ndarray, alive: np.ndarray, target_of: np.ndarray) -> np.ndarray:
    """Runs at the pose (within 0.05 m, 0.02 rad) of an alive run onto the same target (``target_of``,
    (K,)) with more close matches, (K,)."""
    K = len(T)
    theta = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    same = np.linalg.norm(T[:, None, :2, 2] - T[None, :, :2, 2], axis=2) < 0.05
    same &= target_of[:, None] == target_of[None, :]
    same &= np.abs((theta[:, None] - theta[None, :] + np.pi) % (2 * np.pi) - np.pi) < 0.02
    better = (close[None, :] > close[:, None]) | (
        (close[None, :] == close[:, None]) & (np.arange(K)[None, :] < np.arange(K)[:, None])
    )
    return (same & better & alive[None, :] & alive[:, None]).any(axis=1)


def icp_2d_batch(
    source: np.ndarray,
    target: np.ndarray,
    T_inits: np.ndarray,
    *,
    max_iterations: int = 30,
    initial_gate: float = 2.0,
    final_gate: float = 0.3,
    inlier_distance: float = 0.1,
    tolerance: float = 1e-4,
    min_matches: int = 20,
    target_tree: cKDTree | None = None,
    target_normals: tuple[np.ndarray, np.ndarray] | None = None,
    screen: Sequence[tuple[int, float]] = (),
    coarse_stride: int = 1,
    fraction_screen: Sequence[tuple[int, float]] = (),
) -> list[IcpResult]:
    """``icp_2d`` from several initial poses at once: one tree query per iteration for all of them.

    Each start runs exactly the iterations ``icp_2d`` would run from it (same gates, Huber
    weights and stopping rule); only the bookkeeping is shared, which makes five starts cost
    about as much as two single runs.

    Parameters
    ----------
    source, target, max_iterations, initial_gate, final_gate, inlier_distance, tolerance,
    min_matches, target_tree, target_normals
        As for ``icp_2d``.
    T_inits : ndarray, shape (K, 3, 3)
        Initial ``T_target_source`` of each run.
    screen : sequence of (int, float)
        ``(iteration, fraction)`` pairs: at that iteration a run whose inliers (counted as for
        ``inlier_fraction``) are fewer than ``fraction`` of the source points is
        stopped as a failure (not converged), and so is a run that has reached the pose of a
        run with more such matches (within 0.05 m and 0.02 rad: it would end where that one
        ends). Empty screens nothing. A run that far from the fitness an accepted loop needs
        almost never recovers, and most candidate scans of a loop search are not the place.
    coarse_stride : int
        Up to the first screening iteration only every ``coarse_stride``-th source point is matched
        (coarse to fine: the wide early gates need few points to find the basin, and the
        tree queries are most of the cost); 1 uses every point throughout.
    fraction_screen : sequence of (int, float)
        Like ``screen``, the inlier test alone (no test against the other runs' poses): at the
        final gate, runs of one target that come near each other often part again, and the
        one stopped would have been kept. Empty screens nothing.

    Returns
    -------
    list of IcpResult, one per start, in order.
    """
    target = np.asarray(target, dtype=np.float64).reshape(-1, 2)
    T = np.array(T_inits, dtype=np.float64).reshape(-1, 3, 3)
    if len(target) < max(3, min_matches // 2):  # no normals needed: every run fails
        one = (target, None, (np.zeros((len(target), 2)), np.zeros(len(target), dtype=bool)))
    else:
        one = icp_target(target, target_tree, target_normals)
    return icp_2d_targets(
        source,
        [one],
        T,
        np.zeros(len(T), dtype=int),
        max_iterations=max_iterations,
        initial_gate=initial_gate,
        final_gate=final_gate,
        inlier_distance=inlier_distance,
        tolerance=tolerance,
        min_matches=min_matches,
        screen=screen,
        coarse_stride=coarse_stride,
        fraction_screen=fraction_screen,
    )


def icp_2d_targets(
    source: np.ndarray,
    targets: Sequence[IcpTarget],
    T_inits: np.ndarray,
    target_of: np.ndarray,
    *,
    max_iterations: int = 30,
    initial_gate: float = 2.0,
    final_gate: float = 0.3,
    inlier_distance: float = 0.1,
    tolerance: float = 1e-4,
    min_matches: int = 20,
    screen: Sequence[tuple[int, float]] = (),
    coarse_stride: int = 1,
    fraction_screen: Sequence[tuple[int, float]] = (),
) -> list[IcpResult]:
    """``icp_2d_batch`` of one source onto several targets at once, each run onto its own target.

    Every run does exactly the iterations ``icp_2d_batch`` does for it onto its target alone
    (the results are bit-identical): each iteration makes one nearest-neighbour query for all
    runs onto all targets (``nearest_grid.query_stacked``), and the rest of the iteration
    (residuals, weights, normal equations, updates, the screens) is shared by all runs. A loop
    search aligns one query scan onto up to 24 candidate scans, most of them for a few
    iterations: per call, not per point, is where the time went.

    Parameters
    ----------
    source : ndarray, shape (P, 2)
        Scan end points in the source frame [m].
    targets : sequence of (points (Q, 2), NearestGrid, (normals (Q, 2), valid (Q,)))
        Each target's end points, their ``NearestGrid`` (``scan_geometry.icp_target``; anything
        else there, e.g. a ``cKDTree`` or None, is replaced by a grid built here, over that tree
        where it is one) and ``line_normals``.
    T_inits : ndarray, shape (K, 3, 3)
        Initial ``T_target_source`` of each run.
    target_of : ndarray, shape (K,), int
        Index into ``targets`` of each run's target.
    max_iterations, initial_gate, final_gate, inlier_distance, tolerance, min_matches, screen,
    coarse_stride, fraction_screen
        As for ``icp_2d_batch``; a screen's duplicate test compares runs onto the same target only.

    Returns
    -------
    list of IcpResult, one per run, in order.
    """
    source = np.asarray(source, dtype=np.float64).reshape(-1, 2)
    T = np.array(T_inits, dtype=np.float64).reshape(-1, 3, 3)
    target_of = np.asarray(target_of, dtype=int).reshape(-1)
    K, P = len(T), len(source)
    small = np.array([len(points) < max(3, min_matches // 2) for points, _, _ in targets], dtype=bool)
    if P < min_matches or small.all():
        return [IcpResult(T[k], np.zeros((3, 3)), 0.0, float("inf"), False, 0) for k in range(K)]
    grids = [
        index
        if isinstance(index, NearestGrid)
        else grid(points, index if isinstance(index, cKDTree) else None)
        for points, index, _ in targets
    ]
    stacked = stack(grids)
    # the targets' rows stacked, each followed by a row for its grid's "no neighbour" index
    # len(points): not valid, zero normal; a row holds the normal and the point side by side,
    # fetched by one gather an iteration
    sizes = np.array([len(points) for points, _, _ in targets])
    offsets = np.concatenate([[0], np.cumsum(sizes + 1)[:-1]])
    valid_or_none = np.zeros(int(np.sum(sizes + 1)), dtype=bool)
    lines_or_none = np.zeros((len(valid_or_none), 4))
    for (points, _, (normals, valid)), start, size in zip(targets, offsets, sizes, strict=True):
        valid_or_none[start : start + size] = valid
        lines_or_none[start : start + size, :2], lines_or_none[start : start + size, 2:] = normals, points
    half = max(1, max_iterations // 2)
    decay = (final_gate / initial_gate) ** (1.0 / half)
    active = ~small[target_of]
    converged = np.zeros(K, dtype=bool)
    failed = ~active
    iterations = np.zeros(K, dtype=int)
    screens = {int(i): float(f) for i, f in screen if int(i) > 0}
    fraction_screens = {int(i): float(f) for i, f in fraction_screen if int(i) > 0}
    screen_at = min(screens, default=0)
    coarse = source[:: max(1, int(coarse_stride))] if screen_at else source
    for iteration in range(1, max_iterations + 1):
        run = np.flatnonzero(active)
        if len(run) == 0:
            break
        iterations[run] = iteration
        gate = max(final_gate, initial_gate * decay ** (iteration - 1))
        points = coarse if iteration <= screen_at else source
        P = len(points)
        T_run = np.take(T, run, axis=0)
        R, t = T_run[:, :2, :2], T_run[:, :2, 2]
        moved = points @ np.swapaxes(R, 1, 2) + t[:, None, :]  # (k, P, 2)
        dist, idx = query_stacked(stacked, moved, target_of[run], gate)
        idx += offsets[target_of[run]][:, None]  # rows of the stacked target table
        ok = valid_or_none[idx]  # a neighbour within the gate, on a line-like stretch
        counts = np.count_nonzero(ok, axis=1)
        # the coarse points must hold as large a share of matches as the full scan would
        short = counts < (min_matches if points is source else -(-min_matches * P // len(source)))
        if short.any():
            failed[run[short]] = True
            active[run[short]] = False
        # (k, P, 4); rows that are not ok get zero weight below (take: the same rows as
        # lines_or_none[idx], gathered several times faster)
        lines = np.take(lines_or_none, idx, axis=0)
        n = lines[..., :2]
        # n . (moved - q) term by term, as summing the product over its last axis adds them
        r = n[..., 0] * (moved[..., 0] - lines[..., 2]) + n[..., 1] * (moved[..., 1] - lines[..., 3])
        r = np.where(ok, r, 0.0)
        if iteration in screens or iteration in fraction_screens:
            # counted as _finish counts inliers: point-to-line where the target is line-like,
            # point-to-point elsewhere
            point_close = ~ok & (dist <= inlier_distance)
            close = (ok & (np.abs(r) <= inlier_distance)).sum(axis=1) + point_close.sum(axis=1)
            fraction = max(screens.get(iteration, 0.0), fraction_screens.get(iteration, 0.0))
            weak = ~short & (close < fraction * P)
            if iteration in screens:
                weak |= ~short & ~weak & _duplicates(T[run], close, ~short & ~weak, target_of[run])
            failed[run[weak]] = True
            active[run[weak]] = False
            short |= weak
        if short.all():
            continue
        if short.any():
            keep = ~short
            run, ok, n, r, moved, counts = run[keep], ok[keep], n[keep], r[keep], moved[keep], counts[keep]
        # left perturbation exp(delta) T: d q / d theta = J q
        J = np.empty((*n.shape[:2], 3))
        J[..., :2], J[..., 2] = n, n[..., 0] * -moved[..., 1] + n[..., 1] * moved[..., 0]
        absr = np.abs(r)
        ordered = np.where(ok, absr, np.inf)
        ordered.sort(axis=1)
        scale = np.maximum(_sorted_median(ordered, counts) * 1.4826, 0.01)
        w = np.where(ok, 1.0 / np.maximum(1.0, absr / (1.345 * scale[:, None])), 0.0)
        Jt = np.swapaxes(J, 1, 2)
        H = Jt @ (J * w[..., None]) + _DAMPING
        delta = -np.linalg.solve(H, Jt @ (w * r)[..., None])[..., 0]
        T[run] = _se2_stack(delta) @ np.take(T, run, axis=0)
        if gate <= final_gate:  # converged: a small update at the final gate
            done = run[np.linalg.norm(delta, axis=1) < tolerance]
            converged[done] = True
            active[done] = False
    results = []
    for k in range(K):
        if failed[k]:
            results.append(IcpResult(T[k], np.zeros((3, 3)), 0.0, float("inf"), False, int(iterations[k])))
            continue
        target, _, (normals, valid) = targets[target_of[k]]
        results.append(
            _finish(
                T[k],
                source,
                target,
                grids[target_of[k]],
                normals,
                valid,
                final_gate,
                inlier_distance,
                bool(converged[k]),
                int(iterations[k]),
                min_matches,
            )
        )
    return results


def _finish(
    T, source, target, index, normals, valid, gate, inlier_distance, converged, iterations, min_matches
) -> IcpResult:
    """Residuals, inlier fraction and information at the solution (``index``: the target's grid)."""
    moved = source @ T[:2, :2].T + T[:2, 2]
    dist, idx = index.query(moved, distance_upper_bound=gate)
    near = np.isfinite(dist)
    ok = near.copy()
    ok[ok] &= valid[idx[ok]]
    # a point whose target neighbourhood is not line-like is an inlier when it is close
    point_inliers = int(np.sum(near & ~ok & (dist <= inlier_distance)))
    if ok.sum() < min_matches:
        return IcpResult(T, np.zeros((3, 3)), point_inliers / len(source), float("inf"), False, iterations)
    matched = idx[ok]
    n = np.take(normals, matched, axis=0)
    r = np.einsum("pi,pi->p", n, moved[ok] - np.take(target, matched, axis=0))
    inl = np.abs(r) <= inlier_distance
    fraction = float((inl.sum() + point_inliers) / len(source))
    if inl.sum() < min_matches:
        return IcpResult(T, np.zeros((3, 3)), fraction, float("inf"), False, iterations)
    r_in = r[inl]
    sigma2 = max(float(r_in @ r_in) / max(len(r_in) - 3, 1), 1e-6)
    J = _right_jacobian(T, source[ok][inl], n[inl])
    info = J.T @ J / sigma2
    return IcpResult(
        T, 0.5 * (info + info.T), fraction, float(np.sqrt(np.mean(r_in**2))), converged, iterations
    )
