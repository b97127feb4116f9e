"""A rerun recording of a pipeline run: stateless ``log_*`` functions and the observer on top.

This is the only package of loopgraph that imports rerun: ``blueprint`` (the layout), ``log``
(the stateless functions), ``loops`` (the same for the solve's loops), ``recorder`` (the
observer) and ``read`` (reading a file back). Each ``log_*(stream, ...)`` function logs one
kind of result to an explicit ``rerun.RecordingStream`` (never the global one), so a notebook
can log a single result without running the pipeline::

    stream = rr.RecordingStream("loopgraph")
    stream.spawn(default_blueprint=default_blueprint())
    log_loops(stream, run.graph, run.result)

``RerunRecorder`` implements ``backend.observer.PipelineObserver`` with these functions and
writes an ``.rrd`` file that appears only when the run has finished. Entity paths, timelines
and colours are ``eval.recording_layout``'s (its docstring lists what is logged where). Events
after the frames (solve, topology, end) are logged at the last frame.
"""

from loopgraph.eval.recording.blueprint import default_blueprint
from loopgraph.eval.recording.images import encode_image, thumbnail
from loopgraph.eval.recording.log import (
    log_detection,
    log_detections,
    log_image,
    log_images,
    log_odometry_step,
    log_odometry_steps,
    log_position_errors,
    log_similarity,
    log_threshold,
    log_topology,
    log_trajectory,
    log_world,
)
from loopgraph.eval.recording.loops import log_loop_images, log_loop_scans, log_loops
from loopgraph.eval.recording.read import (
    read_recording_instances,
    read_recording_stores,
    read_recording_summary,
    read_recording_values,
)
from loopgraph.eval.recording.recorder import RerunRecorder

__all__ = [
    "RerunRecorder",
    "default_blueprint",
    "encode_image",
    "thumbnail",
    "log_world",
    "log_odometry_step",
    "log_odometry_steps",
    "log_image",
    "log_images",
    "log_detection",
    "log_detections",
    "log_threshold",
    "log_trajectory",
    "log_loops",
    "log_topology",
    "log_position_errors",
    "log_loop_images",
    "log_loop_scans",
    "log_similarity",
    "read_recording_summary",
    "read_recording_instances",
    "read_recording_values",
    "read_recording_stores",
]
