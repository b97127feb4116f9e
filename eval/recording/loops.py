"""Stateless ``log_*`` functions for the loops a solve kept and rejected: the constraints on the
optimised map and, at each kept loop's query frame, its two images or its two scans overlaid.
Entity paths and colours are ``eval.recording_layout``'s; the shared helpers are ``log``'s.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import rerun as rr

from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.eval.recording.images import thumbnail
from loopgraph.eval.recording.log import _jpeg, _log, _segments, set_time, xy_of
from loopgraph.eval.recording_layout import (
    ACCEPTED_COLOUR,
    LOOP_RADII,
    LOOPS_ACCEPTED,
    LOOPS_REJECTED,
    MATCH_MATCHED,
    MATCH_QUERY,
    MATCH_SCAN_MATCHED,
    MATCH_SCAN_QUERY,
    MATCHED_SCAN_COLOUR,
    OPTIMIZED,
    OPTIMIZED_COLOUR,
    QUERY_SCAN_COLOUR,
    REJECTED_COLOUR,
)

__all__ = ["check_result", "log_loop_images", "log_loop_scans", "log_loops"]


def check_result(graph: PoseGraph, result: OptimizationResult) -> tuple[np.ndarray, np.ndarray]:
    accepted = np.asarray(result.loop_accepted, dtype=bool)
    weights = np.asarray(result.loop_weights, dtype=np.float64)
    n = len(graph.loops)
    if accepted.shape != (n,) or weights.shape != (n,):
        raise ValueError(
            f"result has {accepted.shape} accepted flags and {weights.shape} weights for {n} loop constraints"
        )
    return accepted, weights


def log_loops(
    stream: rr.RecordingStream, graph: PoseGraph, result: OptimizationResult, frame: int | None = None
) -> None:
    """Log the optimised trajectory and the loop constraints the solve kept and rejected.

    Parameters
    ----------
    graph : PoseGraph
        The solved graph; its loop constraints are drawn between optimised node positions.
    result : OptimizationResult
        Optimised poses (N, 3, 3) or (N, 4, 4); ``loop_accepted`` and ``loop_weights`` (L,)
        in ``graph.loops`` order.
    frame : int, optional
        Frame to log at (the recorder uses the last one).
    """
    loops = graph.loops
    accepted, weights = check_result(graph, result)
    positions = xy_of(result.poses)
    set_time(stream, frame)
    _log(stream, OPTIMIZED, rr.LineStrips2D([positions], colors=[OPTIMIZED_COLOUR]))
    kinds = ((LOOPS_ACCEPTED, True, ACCEPTED_COLOUR), (LOOPS_REJECTED, False, REJECTED_COLOUR))
    for entity, keep, colour in kinds:
        chosen = [k for k in range(len(loops)) if accepted[k] == keep]
        pairs = [(loops[k].i, loops[k].j) for k in chosen]
        labels = [f"{loops[k].i}-{loops[k].j} w={weights[k]:.2f} s={loops[k].belief:.2f}" for k in chosen]
        _log(
            stream,
            entity,
            rr.LineStrips2D(
                _segments(positions, pairs),
                colors=[colour] * len(pairs),
                labels=labels,
                radii=[LOOP_RADII[keep]] * len(pairs),
            ),
        )


def _query_and_match(graph: PoseGraph, result: OptimizationResult) -> list[tuple[int, int, np.ndarray]]:
    """``(query, match, T_match_query)`` of every kept loop; the query is the later frame."""
    accepted, _ = check_result(graph, result)
    kept = []
    for loop, ok in zip(graph.loops, accepted, strict=True):
        if not ok:
            continue
        # T_i_j is j's pose in i's frame: invert it when i is the query.
        if loop.j > loop.i:
            kept.append((loop.j, loop.i, loop.T_i_j))
        else:
            kept.append((loop.i, loop.j, np.linalg.inv(loop.T_i_j)))
    return kept


def log_loop_images(
    stream: rr.RecordingStream,
    graph: PoseGraph,
    result: OptimizationResult,
    images: Mapping[int, np.ndarray | bytes],
    stamps: Mapping[int, float] | None = None,
) -> int:
    """At each kept loop's query frame, log the query image beside the matched one (thumbnails).

    Parameters
    ----------
    images : mapping of int to ndarray or bytes
        Frame index to image (array, or JPEG bytes from ``encode_image``); loops whose frames
        have no image are skipped.
    stamps : mapping of int to float, optional
        Frame index to time [s], for the ``time`` timeline.

    Returns
    -------
    int
        Number of loops logged.
    """
    stamps = stamps or {}
    logged = 0
    for query, match, _ in _query_and_match(graph, result):
        if query not in images or match not in images:
            continue
        set_time(stream, query, stamps.get(query))
        for entity, frame in ((MATCH_QUERY, query), (MATCH_MATCHED, match)):
            _log(stream, entity, _jpeg(thumbnail(images[frame])))
        logged += 1
    return logged


def log_loop_scans(
    stream: rr.RecordingStream,
    graph: PoseGraph,
    result: OptimizationResult,
    scans: Mapping[int, np.ndarray],
    stamps: Mapping[int, float] | None = None,
) -> int:
    """At each kept loop's query frame, log the query scan and the matched scan overlaid.

    The matched scan is moved into the query's frame by the loop's measured relative pose (SE(2)
    loops only), so a correct loop shows the two scans on top of each other.

    Parameters
    ----------
    scans : mapping of int to ndarray (P, 2)
        Frame index to the scan's end points in the sensor frame [m].
    stamps : mapping of int to float, optional
        Frame index to time [s].

    Returns
    -------
    int
        Number of loops logged.
    """
    stamps = stamps or {}
    logged = 0
    for query, match, T_match_query in _query_and_match(graph, result):
        if query not in scans or match not in scans or T_match_query.shape != (3, 3):
            continue
        T_query_match = np.linalg.inv(T_match_query)
        matched = scans[match] @ T_query_match[:2, :2].T + T_query_match[:2, 2]
        set_time(stream, query, stamps.get(query))
        _log(stream, MATCH_SCAN_QUERY, rr.Points2D(scans[query], colors=[QUERY_SCAN_COLOUR], radii=[0.03]))
        _log(stream, MATCH_SCAN_MATCHED, rr.Points2D(matched, colors=[MATCHED_SCAN_COLOUR], radii=[0.03]))
        logged += 1
    return logged
