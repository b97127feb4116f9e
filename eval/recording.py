"""A rerun recording of a pipeline run, and a reader that checks what a recording holds.

This is the only module of loopgraph that imports rerun. ``RerunRecorder`` implements
``backend.observer.PipelineObserver`` on an explicit ``rerun.RecordingStream`` (never the global
one) and writes an ``.rrd`` file that appears only when the run has finished.

Entity paths, timelines and colours are ``eval.recording_layout``'s (its docstring lists what
is logged where). Events after the frames (solve, topology, end) are logged at the last frame.
"""

from __future__ import annotations

import contextlib
import os
import uuid
import weakref
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.compute as pc
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.eval.recording_layout import (
    ACCEPTED_COLOUR,
    ACCEPTED_COUNT,
    CANDIDATE_COLOUR,
    CANDIDATES,
    DIAGNOSTICS,
    GROUND_TRUTH,
    GROUND_TRUTH_COLOUR,
    LOOP_RADII,
    LOOP_SCORE,
    LOOPS_ACCEPTED,
    LOOPS_REJECTED,
    ODOMETRY,
    ODOMETRY_COLOUR,
    OPTIMIZED,
    OPTIMIZED_COLOUR,
    PANORAMA,
    PLACE_COLOUR,
    POSTERIORS,
    REJECTED_COLOUR,
    ROBOT,
    SIMILARITY,
    TIMELINE_FRAME,
    TIMELINE_TIME,
    TOPOLOGY,
    TOPOLOGY_EDGES,
    TOPOLOGY_PLACES,
    TRAVERSAL_COLOUR,
    WORLD,
    similarity_image,
)
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import Frame, LoopDetection, Sequence

__all__ = [
    "RerunRecorder",
    "default_blueprint",
    "read_recording_summary",
    "read_recording_instances",
    "read_recording_stores",
]

_JPEG_QUALITY = 85
_WORLD_Y_UP = rr.Transform3D(scale=[1.0, -1.0, 1.0])


def default_blueprint() -> rrb.Blueprint:
    """The layout sent with every recording: map, camera, plots and the topological graph."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="world", name="map"),
            rrb.Vertical(
                rrb.Spatial2DView(origin="camera", name="camera"),
                rrb.TimeSeriesView(origin="plots", name="loop detection"),
                rrb.BarChartView(origin=POSTERIORS, name="posterior"),
            ),
            rrb.Vertical(
                rrb.GraphView(origin=TOPOLOGY, name="topology"),
                rrb.Spatial2DView(origin="analysis", name="similarity"),
            ),
            column_shares=[3, 2, 2],
        ),
    )


def _xy(poses: np.ndarray) -> np.ndarray:
    """Planar positions (N, 2) [m] of SE(2) (N, 3, 3) or SE(3) (N, 4, 4) poses (last column)."""
    poses = np.asarray(poses, dtype=np.float64)
    return poses[..., :2, -1]


def _discard(stream: rr.RecordingStream, tmp: Path) -> None:
    """Close ``stream`` and delete its unfinished file (also run when a recorder is dropped)."""
    stream.disconnect()
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)


def _segments(positions: np.ndarray, pairs: list[tuple[int, int]]) -> list[np.ndarray]:
    """One (2, 2) line strip per node pair, from the positions (N, 2)."""
    return [positions[[i, j]] for i, j in pairs]


class RerunRecorder:
    """Pipeline observer writing a rerun recording (``.rrd``).

    Data go to a hidden temporary file beside ``path``; ``on_finished`` flushes and closes the
    stream and renames the file to ``path``, so no half-written recording is ever left there.
    Used as a context manager, a run that raises discards the temporary file, and one that ends
    without ``on_finished`` is finished on exit.

    Parameters
    ----------
    path : path-like
        Output ``.rrd`` file; its folder must exist.
    application_id : str
        Rerun application id (the viewer keys blueprints by it).
    image_every : int
        Log the frame image every this many frames (>= 1); the first frame is always logged.
    recording_id : str or None
        Rerun recording id; a random UUID when None.
    """

    def __init__(
        self,
        path: str | Path,
        application_id: str = "loopgraph",
        *,
        image_every: int = 1,
        recording_id: str | None = None,
    ) -> None:
        path = Path(path)
        if not path.parent.is_dir():
            raise DataError(path, f"output folder {path.parent} does not exist")
        if path.is_dir():
            raise DataError(path, "is a folder, not a recording file")
        if isinstance(image_every, bool) or int(image_every) != image_every or image_every < 1:
            raise ValueError(f"image_every must be a positive integer, got {image_every!r}")
        self.path = path
        self.application_id = application_id
        self.image_every = int(image_every)
        self.recording_id = recording_id or str(uuid.uuid4())
        self._tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.part")
        self._stream = rr.RecordingStream(application_id, recording_id=self.recording_id)
        self._stream.save(self._tmp, default_blueprint=default_blueprint())
        # A recorder dropped (or left at exit) before on_finished leaves no temporary file.
        self._finalizer = weakref.finalize(self, _discard, self._stream, self._tmp)
        self._open = True
        self._frames = 0
        self._last_index: int | None = None
        self._stamps: dict[int, float] = {}
        self._odometry_xy: dict[int, np.ndarray] = {}
        self._odometry_path: list[np.ndarray] = []
        self._ground_truth: list[np.ndarray] = []  # T_world_body (3, 3) or (4, 4) per frame
        self._first_odometry: np.ndarray | None = None
        self._accepted_total = 0
        self._similarity: dict[tuple[int, int], float] = {}

    # -- context manager ---------------------------------------------------------------------

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self._open:
            return
        if exc_type is None:
            self.on_finished({})
        else:
            self.abort()

    def abort(self) -> None:
        """Close the stream and delete the temporary file; ``path`` is left untouched."""
        self._open = False
        self._finalizer()  # runs once; later calls do nothing

    # -- helpers -----------------------------------------------------------------------------

    def _check_open(self) -> None:
        if not self._open:
            raise RuntimeError(f"recorder for {self.path} is already finished")

    def _log(self, entity_path: str, *archetypes: Any, static: bool = False) -> None:
        self._check_open()
        # strict: a malformed batch is a bug here, not something to warn about and drop.
        self._stream.log(entity_path, *archetypes, static=static, strict=True)

    def _set_time(self, index: int | None) -> None:
        """Put the stream at frame ``index`` (and its stamp, when that frame was seen)."""
        if index is None:
            return
        self._stream.set_time(TIMELINE_FRAME, sequence=int(index))
        if index in self._stamps:
            self._stream.set_time(TIMELINE_TIME, duration=self._stamps[index])

    # -- PipelineObserver --------------------------------------------------------------------

    def on_start(self, sequence: Sequence, config: dict[str, Any]) -> None:
        """Name the recording after the sequence."""
        self._check_open()
        self._stream.send_recording_name(sequence.name)
        self._stream.log(WORLD, _WORLD_Y_UP, static=True)

    def on_frame(self, frame: Frame, T_odom_body: np.ndarray) -> None:
        """Log the odometry trajectory so far, the robot position and (every few frames) the image.

        Parameters
        ----------
        frame : Frame
            The frame; its ground truth, if any, is kept for ``world/ground_truth``.
        T_odom_body : ndarray or None, shape (3, 3) or (4, 4)
            Odometry pose of the frame; without one only the image is logged.
        """
        self._check_open()
        self._stamps[frame.index] = float(frame.stamp)
        if frame.ground_truth is not None:
            self._ground_truth.append(np.asarray(frame.ground_truth, dtype=np.float64))
        self._last_index = frame.index
        self._set_time(frame.index)
        if T_odom_body is not None:
            if self._first_odometry is None:
                self._first_odometry = np.asarray(T_odom_body, dtype=np.float64)
            xy = _xy(T_odom_body)
            self._odometry_xy[frame.index] = xy
            self._odometry_path.append(xy)
            self._log(ODOMETRY, rr.LineStrips2D([np.stack(self._odometry_path)], colors=[ODOMETRY_COLOUR]))
            self._log(ROBOT, rr.Points2D([xy], colors=[ODOMETRY_COLOUR], radii=[0.15]))
        if frame.image is not None and self._frames % self.image_every == 0:
            colour_model = "RGB" if frame.image.ndim == 3 else "L"
            self._log(PANORAMA, rr.Image(frame.image, color_model=colour_model).compress(_JPEG_QUALITY))
        self._frames += 1

    def on_detection(self, detection: LoopDetection) -> None:
        """Log the best candidate score, the running count of accepted loops and their segments."""
        self._check_open()
        self._set_time(detection.query)
        if detection.candidates:
            self._log(LOOP_SCORE, rr.Scalars(max(h.score for h in detection.candidates)))
        self._accepted_total += len(detection.accepted)
        self._log(ACCEPTED_COUNT, rr.Scalars(float(self._accepted_total)))
        for h in detection.candidates:
            key = (h.query, h.match)
            self._similarity[key] = max(h.score, self._similarity.get(key, 0.0))
        for key, value in detection.diagnostics.items():
            # Only plottable numbers: a method may also keep flags or labels there.
            numeric = isinstance(value, int | float | np.number) and not isinstance(value, bool)
            if numeric and np.isfinite(value):
                self._log(f"{DIAGNOSTICS}/{key}", rr.Scalars(float(value)))
        for name, vector in detection.distributions.items():
            self._log(f"{POSTERIORS}/{name}", rr.BarChart(vector))
        known = [
            h for h in detection.accepted if h.query in self._odometry_xy and h.match in self._odometry_xy
        ]
        strips = [np.stack([self._odometry_xy[h.query], self._odometry_xy[h.match]]) for h in known]
        # Logged even when empty, so the previous query's segments do not linger.
        self._log(
            CANDIDATES,
            rr.LineStrips2D(
                strips, colors=[CANDIDATE_COLOUR] * len(strips), labels=[f"{h.score:.2f}" for h in known]
            ),
        )

    def on_optimized(self, graph: PoseGraph, result: OptimizationResult) -> None:
        """Log the optimised trajectory and the accepted / rejected loop constraints.

        Parameters
        ----------
        graph : PoseGraph
            The solved graph; its loop constraints are drawn between optimised node positions.
        result : OptimizationResult
            Optimised poses (N, 3, 3) or (N, 4, 4); ``loop_accepted`` and ``loop_weights`` (L,)
            in ``graph.loops`` order.
        """
        self._check_open()
        loops = graph.loops
        accepted = np.asarray(result.loop_accepted, dtype=bool)
        weights = np.asarray(result.loop_weights, dtype=np.float64)
        if accepted.shape != (len(loops),) or weights.shape != (len(loops),):
            raise ValueError(
                f"result has {accepted.shape} accepted flags and {weights.shape} weights "
                f"for {len(loops)} loop constraints"
            )
        positions = _xy(result.poses)
        self._set_time(self._last_index)
        self._log(OPTIMIZED, rr.LineStrips2D([positions], colors=[OPTIMIZED_COLOUR]))
        kinds = ((LOOPS_ACCEPTED, True, ACCEPTED_COLOUR), (LOOPS_REJECTED, False, REJECTED_COLOUR))
        for entity, keep, colour in kinds:
            chosen = [k for k in range(len(loops)) if accepted[k] == keep]
            pairs = [(loops[k].i, loops[k].j) for k in chosen]
            labels = [f"{loops[k].i}-{loops[k].j} w={weights[k]:.2f} s={loops[k].belief:.2f}" for k in chosen]
            self._log(
                entity,
                rr.LineStrips2D(
                    _segments(positions, pairs),
                    colors=[colour] * len(pairs),
                    labels=labels,
                    radii=[LOOP_RADII[keep]] * len(pairs),
                ),
            )

    def on_topology(self, topology: Any) -> None:
        """Log the topological map: a graph for the graph view and points / lines for the map.

        Parameters
        ----------
        topology : TopologicalMap
            Anything with a networkx ``graph`` whose nodes carry ``x``, ``y`` [m] and ``members``
            (frame indices) and whose edges carry ``kind`` (``"traversal"`` or ``"loop"``).
        """
        self._check_open()
        graph = topology.graph
        nodes = list(graph.nodes)
        ids = [str(n) for n in nodes]
        positions = np.array([[graph.nodes[n]["x"], graph.nodes[n]["y"]] for n in nodes], dtype=np.float64)
        positions = positions.reshape(-1, 2)
        labels = [f"{n} ({len(graph.nodes[n].get('members', ()))})" for n in nodes]
        row = {n: k for k, n in enumerate(nodes)}
        edges = list(graph.edges(data="kind"))
        colours = [ACCEPTED_COLOUR if kind == "loop" else TRAVERSAL_COLOUR for _, _, kind in edges]
        self._set_time(self._last_index)
        self._log(
            TOPOLOGY,
            rr.GraphNodes(ids, positions=positions, labels=labels, colors=[PLACE_COLOUR] * len(ids)),
            rr.GraphEdges([(str(u), str(v)) for u, v, _ in edges], graph_type="undirected"),
        )
        self._log(TOPOLOGY_PLACES, rr.Points2D(positions, labels=ids, colors=[PLACE_COLOUR] * len(ids)))
        self._log(
            TOPOLOGY_EDGES,
            rr.LineStrips2D(_segments(positions, [(row[u], row[v]) for u, v, _ in edges]), colors=colours),
        )

    def _ground_truth_in_odometry(self) -> np.ndarray:
        """Ground-truth positions (N, 2) [m] moved so the first pose sits on the first odometry pose."""
        truth = np.stack(self._ground_truth)
        if self._first_odometry is None or self._first_odometry.shape != truth.shape[1:]:
            return _xy(truth)
        T_odom_world = self._first_odometry @ np.linalg.inv(truth[0])
        return _xy(T_odom_world @ truth)

    def on_finished(self, outputs: dict[str, Any]) -> None:
        """Log the ground truth, flush and close the stream, and move the file to ``path``."""
        if not self._open:
            return
        if self._ground_truth:
            # Static: the reference is shown at every time, not only after the run.
            self._log(
                GROUND_TRUTH,
                rr.LineStrips2D([self._ground_truth_in_odometry()], colors=[GROUND_TRUTH_COLOUR]),
                static=True,
            )
        if self._similarity:
            n = 1 + max(max(self._stamps, default=0), *(max(k) for k in self._similarity))
            self._set_time(self._last_index)
            self._log(SIMILARITY, rr.Image(similarity_image(self._similarity, n), color_model="L"))
        self._finalizer.detach()
        self._open = False
        self._stream.flush()
        self._stream.disconnect()  # closes the file sink (writes the footer) before the rename
        try:
            os.replace(self._tmp, self.path)
        except OSError:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._tmp)
            raise


# -- reading a recording back -----------------------------------------------------------------


def _reader(path: str | Path) -> RrdReader:
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "recording not found")
    try:
        return RrdReader(path)
    except (RuntimeError, ValueError) as exc:
        raise DataError(path, f"cannot read recording: {exc}") from None


def _chunks(path: str | Path):
    """The chunks of the file's first recording store (not its blueprint)."""
    try:
        yield from _reader(path).stream()
    except (RuntimeError, ValueError) as exc:
        raise DataError(path, f"cannot read recording: {exc}") from None


def _user_entity(entity_path: str) -> str | None:
    """``world/x`` for ``/world/x``; None for rerun's own entities (``/__properties`` ...)."""
    name = entity_path.lstrip("/")
    return None if name.startswith("__") else name


def read_recording_summary(path: str | Path) -> dict[str, Any]:
    """Which entities an ``.rrd`` file's recording holds, and how many rows (log calls) each.

    Parameters
    ----------
    path : path-like
        An ``.rrd`` file.

    Returns
    -------
    dict
        ``"entities"``: set of entity paths without the leading slash (``"camera/panorama"``);
        ``"counts"``: dict entity path → number of rows. Rerun's own entities
        (``__properties``) are left out.
    """
    counts: dict[str, int] = {}
    for chunk in _chunks(path):
        name = _user_entity(chunk.entity_path)
        if name is not None:
            counts[name] = counts.get(name, 0) + chunk.num_rows
    return {"entities": set(counts), "counts": counts}


def read_recording_instances(path: str | Path, entity_path: str, component: str) -> list[int]:
    """Number of instances (strips, points, nodes ...) in each row of one entity, in log order.

    Parameters
    ----------
    path : path-like
        An ``.rrd`` file.
    entity_path : str
        E.g. ``"world/loops/accepted"``.
    component : str
        Column name ``Archetype:field``, e.g. ``"LineStrips2D:strips"``.

    Returns
    -------
    list of int
        One count per row that holds the component, ordered by rerun row id (log order).
    """
    rows: list[tuple[bytes, int]] = []
    for chunk in _chunks(path):
        if _user_entity(chunk.entity_path) != entity_path.lstrip("/"):
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        ids = batch.column("rerun.controls.RowId").to_pylist()
        lengths = pc.fill_null(pc.list_value_length(batch.column(component)), 0).to_pylist()
        rows.extend(zip(ids, lengths, strict=True))
    # Row ids are time-ordered UIDs whose bytes sort chronologically.
    return [n for _, n in sorted(rows)]


def read_recording_stores(path: str | Path) -> list[tuple[str, str]]:
    """``(kind, application_id)`` of every store in the file: ``"recording"`` and ``"blueprint"``."""
    reader = _reader(path)
    try:
        stores = [*reader.recordings(), *reader.blueprints()]
    except (RuntimeError, ValueError) as exc:
        raise DataError(path, f"cannot read recording: {exc}") from None
    return [(s.kind, s.application_id) for s in stores]
