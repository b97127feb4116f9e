"""Stateless ``log_*(stream, ...)`` functions: each logs one kind of result to an explicit
``rerun.RecordingStream`` (never the global one), so a notebook can log a single result without
running the pipeline. Entity paths, timelines and colours are ``eval.recording_layout``'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import rerun as rr

from loopgraph.eval.metrics import position_errors
from loopgraph.eval.recording.images import encode_image
from loopgraph.eval.recording_layout import (
    ACCEPTED_COLOUR,
    ACCEPTED_COUNT,
    CANDIDATE_COLOUR,
    CANDIDATES,
    ERROR_ODOMETRY,
    ERROR_OPTIMIZED,
    GRAPH_SCALE,
    LOOP_SCORE,
    ODOMETRY,
    ODOMETRY_COLOUR,
    OPTIMIZED,
    OPTIMIZED_COLOUR,
    PANORAMA,
    PLACE_COLOUR,
    POSTERIORS,
    ROBOT,
    SCORE_THRESHOLD,
    SIMILARITY,
    THRESHOLD_COLOUR,
    TIMELINE_FRAME,
    TIMELINE_TIME,
    TOPOLOGY,
    TOPOLOGY_EDGES,
    TOPOLOGY_LOOP_LINKS,
    TOPOLOGY_PLACES,
    TRAVERSAL_COLOUR,
    WORLD,
    diagnostic_kind,
    place_label,
    similarity_image,
)
from loopgraph.frontend.types import LoopDetection, Trajectory

_WORLD_Y_UP = rr.Transform3D(scale=[1.0, -1.0, 1.0])


def xy_of(poses: np.ndarray) -> np.ndarray:
    """Planar positions (N, 2) [m] of SE(2) (N, 3, 3) or SE(3) (N, 4, 4) poses (last column)."""
    poses = np.asarray(poses, dtype=np.float64)
    return poses[..., :2, -1]


def set_time(stream: rr.RecordingStream, frame: int | None, stamp: float | None = None) -> None:
    """Put the stream at frame ``frame`` (and time ``stamp`` [s], when known); None leaves it."""
    if frame is not None:
        stream.set_time(TIMELINE_FRAME, sequence=int(frame))
    if stamp is not None:
        stream.set_time(TIMELINE_TIME, duration=float(stamp))


def _log(stream: rr.RecordingStream, entity_path: str, *archetypes: Any, static: bool = False) -> None:
    # strict: a malformed batch is a bug here, not something to warn about and drop.
    stream.log(entity_path, *archetypes, static=static, strict=True)


def _segments(positions: np.ndarray, pairs: list[tuple[int, int]]) -> list[np.ndarray]:
    """One (2, 2) line strip per node pair, from the positions (N, 2)."""
    return [positions[[i, j]] for i, j in pairs]


def _jpeg(contents: bytes) -> rr.EncodedImage:
    return rr.EncodedImage(contents=contents, media_type="image/jpeg")


def log_world(stream: rr.RecordingStream) -> None:
    """The static mirror on ``world`` that makes the 2-D views draw y up."""
    _log(stream, WORLD, _WORLD_Y_UP, static=True)


def _times(frames: Any, stamps: Any = None) -> list[rr.TimeColumn]:
    """Index columns of ``send_columns``: frame numbers (F,) and, when known, stamps (F,) [s]."""
    index = [rr.TimeColumn(TIMELINE_FRAME, sequence=np.asarray(frames, dtype=np.int64).reshape(-1))]
    if stamps is not None:
        index.append(rr.TimeColumn(TIMELINE_TIME, duration=np.asarray(stamps, dtype=np.float64).reshape(-1)))
    return index


def _send(stream: rr.RecordingStream, entity_path: str, index: list[rr.TimeColumn], columns: Any) -> None:
    stream.send_columns(entity_path, indexes=index, columns=columns, strict=True)


def _colours(colour: tuple[int, ...], count: int) -> np.ndarray:
    """``colour`` repeated ``count`` times, as the (count, 3 or 4) uint8 array ``columns`` needs."""
    return np.tile(np.asarray(colour, dtype=np.uint8), (count, 1))


def log_odometry_steps(
    stream: rr.RecordingStream,
    frames: Any,
    xy: np.ndarray,
    previous_xy: np.ndarray | None = None,
    stamps: Any = None,
) -> None:
    """Log the odometry positions of consecutive frames: the robot, and one segment per frame.

    One ``send_columns`` call per entity serves all frames, so a recorder that buffers a few
    hundred frames pays rerun's per-call cost once, not per frame. Only the new segment of a frame
    is sent (the blueprint shows all segments up to the selected frame): a run of N frames costs
    O(N) data, not O(N^2).

    Parameters
    ----------
    stream : rerun.RecordingStream
    frames : array_like of int, shape (F,)
        Frame indices, in order.
    xy : ndarray, shape (F, 2)
        Odometry positions [m] of those frames.
    previous_xy : ndarray, shape (2,), optional
        Position of the frame before ``frames[0]``; without it the first segment has zero length.
    stamps : array_like of float, shape (F,), optional
        Frame stamps [s] for the time timeline.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    first = xy[:1] if previous_xy is None else np.asarray(previous_xy, dtype=np.float64).reshape(1, 2)
    segments = np.stack([np.vstack([first, xy[:-1]]), xy], axis=1)  # (F, 2, 2)
    count = len(xy)
    index = _times(frames, stamps)
    strips = rr.LineStrips2D.columns(strips=list(segments), colors=_colours(ODOMETRY_COLOUR, count))
    _send(stream, ODOMETRY, index, strips)
    robot = rr.Points2D.columns(
        positions=xy, colors=_colours(ODOMETRY_COLOUR, count), radii=np.full(count, 0.15)
    )
    _send(stream, ROBOT, index, robot)


def log_odometry_step(
    stream: rr.RecordingStream,
    frame: int,
    xy: np.ndarray,
    previous_xy: np.ndarray | None = None,
    stamp: float | None = None,
) -> None:
    """Log one frame's odometry position: the robot, and the segment from the previous one
    (``log_odometry_steps`` for one frame)."""
    log_odometry_steps(
        stream, [frame], np.reshape(xy, (1, 2)), previous_xy, None if stamp is None else [stamp]
    )


def log_images(stream: rr.RecordingStream, frames: Any, images: list[bytes], stamps: Any = None) -> None:
    """Log JPEG images (one per frame of ``frames`` (F,), from ``encode_image``) at ``camera/panorama``."""
    if not images:
        return
    blobs = rr.EncodedImage.columns(blob=images, media_type=["image/jpeg"] * len(images))
    _send(stream, PANORAMA, _times(frames, stamps), blobs)


def log_image(
    stream: rr.RecordingStream, frame: int, image: np.ndarray | bytes, stamp: float | None = None
) -> None:
    """Log a frame's image (an array, or JPEG bytes from ``encode_image``) at ``camera/panorama``."""
    contents = image if isinstance(image, bytes) else encode_image(image)
    log_images(stream, [frame], [contents], None if stamp is None else [stamp])


def _numeric(value: Any) -> bool:
    # Only plottable numbers: a method may also keep flags or labels in its diagnostics.
    return (
        isinstance(value, int | float | np.number)
        and not isinstance(value, bool)
        and bool(np.isfinite(value))
    )


def log_detections(
    stream: rr.RecordingStream,
    detections: list[LoopDetection],
    accepted_totals: Any,
    positions: Mapping[int, np.ndarray] | None = None,
    stamps: Any = None,
    diagnostic_kinds: dict[str, str] | None = None,
) -> None:
    """Log answers of the loop-closure method, each at its query frame (one call per entity).

    Parameters
    ----------
    stream : rerun.RecordingStream
    detections : list of LoopDetection
        In query order.
    accepted_totals : array_like of int, shape (D,)
        Loops the method accepted up to each detection, that one included, late ones for earlier
        queries too (``plots/counts/accepted``).
    positions : mapping of int to ndarray (2,), optional
        Odometry x, y [m] by frame index: the accepted candidates are drawn between them.
    stamps : array_like of float, shape (D,), optional
        Stamps [s] of the query frames, for the time timeline.
    diagnostic_kinds : dict of str to str, optional
        The plot each diagnostics key went to in earlier calls (``diagnostic_kind``); keys new to
        it are added, so a caller logging in batches keeps every series in one plot.
    """
    if not detections:
        return
    frames = np.array([d.query for d in detections], dtype=np.int64)
    stamps = None if stamps is None else np.asarray(stamps, dtype=np.float64)

    def at(rows: list[int]) -> list[rr.TimeColumn]:
        return _times(frames[rows], None if stamps is None else stamps[rows])

    everyone = list(range(len(detections)))
    scored = [k for k, d in enumerate(detections) if d.candidates]
    if scored:
        best = [max(h.score for h in detections[k].candidates) for k in scored]
        _send(stream, LOOP_SCORE, at(scored), rr.Scalars.columns(scalars=np.asarray(best, dtype=np.float64)))
    totals = np.asarray(accepted_totals, dtype=np.float64).reshape(-1)
    _send(stream, ACCEPTED_COUNT, at(everyone), rr.Scalars.columns(scalars=totals))
    series: dict[str, tuple[list[int], list[float]]] = {}
    for k, d in enumerate(detections):
        for key, value in d.diagnostics.items():
            if _numeric(value):
                rows, values = series.setdefault(key, ([], []))
                rows.append(k)
                values.append(float(value))
    kinds = {} if diagnostic_kinds is None else diagnostic_kinds
    for key, (rows, values) in series.items():
        kind = kinds.setdefault(key, diagnostic_kind(values))
        _send(stream, f"{kind}/{key}", at(rows), rr.Scalars.columns(scalars=np.asarray(values)))
    for k, d in enumerate(detections):
        if d.distributions:  # a bar chart is one tensor per row: rerun has no column form for it
            set_time(stream, int(frames[k]), None if stamps is None else float(stamps[k]))
            for name, vector in d.distributions.items():
                _log(stream, f"{POSTERIORS}/{name}", rr.BarChart(vector))
    positions = positions or {}
    # a loop accepted late for an earlier query is drawn at the frame that decided it
    known = [[h for h in d.decided if h.query in positions and h.match in positions] for d in detections]
    strips = [np.stack([positions[h.query], positions[h.match]]) for row in known for h in row]
    labels = [f"{h.score:.2f}" for row in known for h in row]
    # A row for every detection, empty ones too, so the previous query's segments do not linger.
    candidates = rr.LineStrips2D.columns(
        strips=strips, colors=_colours(CANDIDATE_COLOUR, len(strips)), labels=labels
    ).partition([len(row) for row in known])
    _send(stream, CANDIDATES, at(everyone), candidates)


def log_detection(
    stream: rr.RecordingStream,
    detection: LoopDetection,
    accepted_total: int,
    positions: Mapping[int, np.ndarray] | None = None,
    stamp: float | None = None,
) -> None:
    """Log one answer of the loop-closure method at its query frame (``log_detections`` for one)."""
    log_detections(stream, [detection], [accepted_total], positions, None if stamp is None else [stamp])


def log_threshold(stream: rr.RecordingStream, threshold: float, first: int, last: int) -> None:
    """Draw the acceptance threshold as a line in the scores plot, from frame ``first`` to ``last``."""
    frames = np.array(sorted({int(first), int(last)}), dtype=np.int64)
    _log(stream, SCORE_THRESHOLD, rr.SeriesLines(colors=[THRESHOLD_COLOUR], names=["threshold"]), static=True)
    stream.send_columns(
        SCORE_THRESHOLD,
        indexes=[rr.TimeColumn(TIMELINE_FRAME, sequence=frames)],
        columns=rr.Scalars.columns(scalars=np.full(len(frames), float(threshold))),
        strict=True,
    )


def log_trajectory(
    stream: rr.RecordingStream, positions: np.ndarray, entity: str = OPTIMIZED, colour=OPTIMIZED_COLOUR,
    *, frame: int | None = None, static: bool = False,
) -> None:  # fmt: skip
    """Log a whole trajectory (positions (N, 2) [m], or poses (N, 3, 3) / (N, 4, 4)) as one strip."""
    positions = np.asarray(positions, dtype=np.float64)
    xy = xy_of(positions) if positions.ndim == 3 else positions.reshape(-1, 2)
    set_time(stream, frame)
    _log(stream, entity, rr.LineStrips2D([xy], colors=[colour]), static=static)


def log_topology(stream: rr.RecordingStream, topology: Any, frame: int | None = None) -> None:
    """Log the topological map: a graph for the graph view and points / lines for the map.

    Parameters
    ----------
    topology : TopologicalMap
        Anything with a networkx ``graph`` whose nodes carry ``x``, ``y`` [m], ``members``
        (frame indices) and optionally ``loops`` (loops closed inside the place), and whose edges
        carry ``kind`` (``"traversal"`` or ``"loop"``).
    frame : int, optional
        Frame to log at (the recorder uses the last one).
    """
    graph = topology.graph
    nodes = list(graph.nodes)
    ids = [str(n) for n in nodes]
    positions = np.array([[graph.nodes[n]["x"], graph.nodes[n]["y"]] for n in nodes], dtype=np.float64)
    positions = positions.reshape(-1, 2)
    # The graph view draws y downwards and in UI points: mirror and scale the metres.
    ui = positions * np.array([GRAPH_SCALE, -GRAPH_SCALE])
    row = {n: k for k, n in enumerate(nodes)}
    edges = list(graph.edges(data="kind"))
    traversals = [(str(u), str(v)) for u, v, kind in edges if kind != "loop"]
    links = [(u, v) for u, v, kind in edges if kind == "loop"]
    colours = [ACCEPTED_COLOUR if kind == "loop" else TRAVERSAL_COLOUR for _, _, kind in edges]
    labels = [place_label(n, graph.nodes[n]) for n in nodes]
    set_time(stream, frame)
    _log(
        stream,
        TOPOLOGY,
        rr.GraphNodes(ids, positions=ui, labels=labels, colors=[PLACE_COLOUR] * len(ids)),
        rr.GraphEdges(traversals, graph_type="undirected"),
    )
    # Node ids are per entity: the loop links get their own (unlabelled) copies of their end places,
    # so that they are drawn as arrows, apart from the traversals.
    ends = sorted({n for edge in links for n in edge}, key=row.__getitem__)
    _log(
        stream,
        TOPOLOGY_LOOP_LINKS,
        rr.GraphNodes(
            [str(n) for n in ends],
            positions=ui[[row[n] for n in ends]].reshape(-1, 2),
            colors=[ACCEPTED_COLOUR] * len(ends),
            show_labels=False,
        ),
        rr.GraphEdges([(str(u), str(v)) for u, v in links], graph_type="directed"),
    )
    _log(stream, TOPOLOGY_PLACES, rr.Points2D(positions, labels=ids, colors=[PLACE_COLOUR] * len(ids)))
    _log(
        stream,
        TOPOLOGY_EDGES,
        rr.LineStrips2D(_segments(positions, [(row[u], row[v]) for u, v, _ in edges]), colors=colours),
    )


def _trajectory(stamps: np.ndarray, poses: np.ndarray) -> Trajectory:
    """Poses (N, 3, 3) or (N, 4, 4) as a ``Trajectory`` on the z = 0 plane for the SE(2) fit."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape[1:] == (3, 3):
        lifted = np.tile(np.eye(4), (len(poses), 1, 1))
        lifted[:, :2, :2] = poses[:, :2, :2]
        lifted[:, :2, 3] = poses[:, :2, 2]
        poses = lifted
    return Trajectory(np.asarray(stamps, dtype=np.float64), poses)


def log_position_errors(
    stream: rr.RecordingStream,
    frames: np.ndarray,
    stamps: np.ndarray,
    ground_truth: np.ndarray,
    odometry: np.ndarray,
    optimized: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Log each frame's position error [m] against the ground truth, before and after the solve.

    Every trajectory is first moved onto the ground truth by the best rigid SE(2) motion
    (``eval.alignment.align(..., "se2")``), as ``metrics.json``'s ATE is, so the RMSE of each
    plotted series is that ATE. Sent as whole columns (one call per series).

    Parameters
    ----------
    frames : ndarray, shape (N,), int
        Frame indices.
    stamps : ndarray, shape (N,)
        Frame times [s], strictly increasing.
    ground_truth, odometry, optimized : ndarray, shape (N, 3, 3) or (N, 4, 4)
        ``T_world_body`` poses; ``optimized`` may be None (odometry only).

    Returns
    -------
    dict
        ``"odometry"`` (and ``"optimized"``): the errors (N,) [m] that were logged.
    """
    frames = np.asarray(frames, dtype=np.int64)
    reference = _trajectory(stamps, ground_truth)
    series = {"odometry": (ERROR_ODOMETRY, odometry, ODOMETRY_COLOUR)}
    if optimized is not None:
        series["optimized"] = (ERROR_OPTIMIZED, optimized, OPTIMIZED_COLOUR)
    errors: dict[str, np.ndarray] = {}
    for name, (entity, poses, colour) in series.items():
        errors[name] = position_errors(_trajectory(stamps, poses), reference, "se2")
        _log(stream, entity, rr.SeriesLines(colors=[colour], names=[name]), static=True)
        stream.send_columns(
            entity,
            indexes=[
                rr.TimeColumn(TIMELINE_FRAME, sequence=frames),
                rr.TimeColumn(TIMELINE_TIME, duration=np.asarray(stamps, dtype=np.float64)),
            ],
            columns=rr.Scalars.columns(scalars=errors[name]),
            strict=True,
        )
    return errors


def log_similarity(
    stream: rr.RecordingStream, scores: Mapping[tuple[int, int], float], n: int, frame: int | None = None
) -> None:
    """Log the similarity matrix of ``(query, match) -> score`` over ``n`` frames (see layout)."""
    set_time(stream, frame)
    _log(stream, SIMILARITY, rr.Image(similarity_image(dict(scores), n), color_model="L"))
