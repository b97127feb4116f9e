"""The library API that ``loopgraph``'s CLI wraps: ``process``, ``detect``, ``optimize``, ``evaluate``.

``evaluate`` and ``evaluate_pair`` live in ``eval.trajectory_evaluation`` and are re-exported here.

Each function takes plain arguments or the typed configuration, returns its result as a frozen
dataclass, and writes files only when given an output folder (staged and renamed into place,
``frontend.atomic.staged_folder``). Re-exported as ``loopgraph.process`` and so on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from loopgraph.backend.config import BackendConfig
from loopgraph.backend.pipeline import PipelineResult, run_pipeline
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.eval.config_io import json_text
from loopgraph.eval.run_config import (
    RunConfig,
    load_run_config,
    resolve_method,
    run_config_from_mapping,
    with_overrides,
)
from loopgraph.eval.trajectory_evaluation import evaluate, evaluate_pair
from loopgraph.frontend.atomic import atomic_write_text, check_output_file, check_output_folder, staged_folder
from loopgraph.frontend.datasets import open_dataset
from loopgraph.frontend.types import Sequence, Trajectory

__all__ = [
    "ProcessResult",
    "DetectResult",
    "OptimizeResult",
    "process",
    "detect",
    "optimize",
    "evaluate",
    "evaluate_pair",
    "RECORDING_NAME",
    "as_run_config",
]

RECORDING_NAME = "recording.rrd"


@dataclass(frozen=True)
class ProcessResult:
    """What ``process`` returns.

    Attributes
    ----------
    config : RunConfig
        The configuration the run used (what ``config.toml`` holds).
    sequence : Sequence
    run : PipelineResult
        Trajectories, detections, pose graph, solution, topological map, timing.
    metrics : dict
        ``metrics.json``'s figures.
    out : Path or None
        The run folder, when one was written.
    recording : Path or None
        The rerun recording, when one was written.
    """

    config: RunConfig
    sequence: Sequence
    run: PipelineResult
    metrics: dict[str, Any]
    out: Path | None = None
    recording: Path | None = None


def as_run_config(config: RunConfig | str | Path | Mapping | None) -> RunConfig:
    if config is None:
        return RunConfig()
    if isinstance(config, RunConfig):
        return config
    if isinstance(config, Mapping):
        return run_config_from_mapping(config)
    return load_run_config(config)


def _recording_target(
    config: RunConfig, out: Path | None, recording: str | Path | bool | None
) -> Path | None:
    if recording is None:
        recording = config.outputs.recording
    if recording is False:
        return None
    if recording is True:
        if out is None:
            raise ValueError("recording = true needs an output folder (out) or a recording file name")
        return out / RECORDING_NAME
    return check_output_file(recording)


def process(
    dataset: str | Path | None = None,
    *,
    method: str | None = None,
    robust: str | None = None,
    config: RunConfig | str | Path | Mapping | None = None,
    dataset_options: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    overwrite: bool = False,
    recording: str | Path | bool | None = None,
    observers: Iterable[Any] = (),
) -> ProcessResult:
    """Detect loops, optimise, derive the topological map; write the run folder if ``out`` is given.

    Parameters
    ----------
    dataset : str or path, optional
        ``"synthetic"``, a ``simulate`` folder or a CARMEN log; default: the configuration's
        (``"synthetic"`` without one).
    method, robust : str, optional
        Override the configuration's method / robust back-end option.
    config : RunConfig, path of a ``config.toml``, mapping of its tables, or None (defaults)
    dataset_options : mapping, optional
        Dataset options on top of the configuration's (``seed``, ``frames``, ``odometry`` ...).
    out : path, optional
        Run folder; refused if it is not empty unless ``overwrite``. Written all at once.
    overwrite : bool
        Replace an existing run folder as a whole.
    recording : bool or path, optional
        Write a rerun recording: True for ``out/recording.rrd``, a path for another file;
        default ``config.outputs.recording``.
    observers : iterable
        Pipeline observers (``backend.observer.PipelineObserver``), e.g. a progress bar.

    Returns
    -------
    ProcessResult

    Raises
    ------
    DataError
        Bad input or output location, found before any processing where it can be.
    """
    run_config = with_overrides(
        as_run_config(config), dataset=dataset, method=method, robust=robust, dataset_options=dataset_options
    )
    out_path = check_output_folder(out, overwrite) if out is not None else None
    target = _recording_target(run_config, out_path, recording)
    if target is not None and not run_config.outputs.recording:
        run_config = _with_recording_flag(run_config)
    sequence = open_dataset(run_config.dataset)
    from loopgraph.frontend.methods import make_method

    run_config = resolve_method(run_config, sequence.sensors)
    method_obj = make_method(run_config.method.name, run_config.method.options)
    if out_path is None:
        return _process(sequence, method_obj, run_config, None, target, observers)
    with staged_folder(out_path, overwrite) as stage:
        result = _process(sequence, method_obj, run_config, stage, target, observers, final=out_path)
    return result


def _with_recording_flag(config: RunConfig) -> RunConfig:
    """``config`` with ``outputs.recording = true`` (a run that wrote a recording says so)."""
    return dataclasses.replace(config, outputs=dataclasses.replace(config.outputs, recording=True))


def _process(sequence, method, config: RunConfig, stage: Path | None, target: Path | None,
             observers: Iterable[Any], final: Path | None = None) -> ProcessResult:  # fmt: skip
    from loopgraph.eval.outputs import run_metrics, write_outputs

    observers = list(observers)
    recorder, recording = None, target
    if target is not None:
        from loopgraph.eval.recording import RerunRecorder

        # a recording inside the run folder is written into the staged folder
        inside = final is not None and _is_within(target, final)
        path = stage / target.resolve().relative_to(final.resolve()) if inside else target
        path.parent.mkdir(parents=True, exist_ok=True)
        recorder = RerunRecorder(path)
        observers.append(recorder)

    outputs: dict[str, Any] = {}

    def finish(run: PipelineResult) -> dict[str, Any]:
        if stage is None:
            outputs["metrics"] = run_metrics(sequence, run, config.outputs.loop_tolerance)
        else:
            outputs.update(metrics=write_outputs(stage, sequence, run, config), out=str(final))
        return outputs

    try:
        run = run_pipeline(
            sequence, method, config.backend, observers, finish=finish, loop_filter=config.filter.options
        )
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    return ProcessResult(config, sequence, run, outputs["metrics"], final, recording)


def _is_within(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class DetectResult:
    """What ``detect`` returns.

    Attributes
    ----------
    config : RunConfig
        The configuration the run used (its ``dataset``, ``method`` and ``detect`` tables).
    sequence : Sequence
    frontend : FrontendResult
        Every detection, the method's final hypotheses and per-frame timing.
    truth : ndarray, shape (N, N), bool, or None
        The ground truth it was scored against.
    evaluation : LoopEvaluation or None
        The precision / recall curve (None without ground truth).
    metrics : dict
        ``metrics.json``'s figures.
    out : Path or None
    """

    config: RunConfig
    sequence: Sequence
    frontend: Any
    truth: np.ndarray | None
    evaluation: Any
    metrics: dict[str, Any]
    out: Path | None = None


def detect(
    dataset: str | Path | None = None,
    *,
    method: str | None = None,
    config: RunConfig | str | Path | Mapping | None = None,
    dataset_options: Mapping[str, Any] | None = None,
    truth: str | Path | None = None,
    tolerance: int | None = None,
    min_gap: int | None = None,
    out: str | Path | None = None,
    overwrite: bool = False,
    observers: Iterable[Any] = (),
) -> DetectResult:
    """Run only the loop-closure method on a sequence (no odometry needed) and score it.

    Parameters
    ----------
    dataset, method, config, dataset_options, out, overwrite, observers
        As for ``process``; any sequence with images or scans (Lip6 Outdoor, an image folder,
        a ``simulate`` folder, ``"synthetic"``, a CARMEN log).
    truth : path, optional
        Ground-truth loop matrix or pair list (default: the dataset's own, see ``eval.detect``).
    tolerance, min_gap : int, optional
        Override the configuration's ``[detect]`` scoring (frames).

    Returns
    -------
    DetectResult
    """
    from loopgraph.backend.pipeline import run_frontend
    from loopgraph.eval.detect import detect_metrics, loop_truth_for, write_detections
    from loopgraph.frontend.methods import make_method

    run_config = with_overrides(
        as_run_config(config), dataset=dataset, method=method, dataset_options=dataset_options
    )
    changes = {
        k: v for k, v in (("truth", truth), ("tolerance", tolerance), ("min_gap", min_gap)) if v is not None
    }
    if changes:
        if "truth" in changes:
            changes["truth"] = str(changes["truth"])
        run_config = dataclasses.replace(run_config, detect=dataclasses.replace(run_config.detect, **changes))
    out_path = check_output_folder(out, overwrite) if out is not None else None
    sequence = open_dataset(run_config.dataset)
    run_config = resolve_method(run_config, sequence.sensors)
    truth_matrix, source = loop_truth_for(sequence, run_config.detect)
    method_obj = make_method(run_config.method.name, run_config.method.options)
    observers = tuple(observers)
    for observer in observers:
        if hasattr(observer, "on_start"):
            observer.on_start(sequence, {"method": method_obj.config})
    front = run_frontend(sequence, method_obj, observers)
    metrics, evaluation = detect_metrics(front, truth_matrix, run_config.detect, source)
    metrics = {"method": run_config.method.name, "dataset": sequence.name, **metrics}
    if out_path is not None:
        from loopgraph.eval.run_config import dumps_run_config

        with staged_folder(out_path, overwrite) as stage:
            title = f"{run_config.method.name} on {sequence.name}"
            write_detections(stage, front, metrics, evaluation, title)
            atomic_write_text(stage / "config.toml", dumps_run_config(run_config))
    outputs = {"metrics": metrics, **({"out": str(out_path)} if out_path is not None else {})}
    for observer in observers:
        if hasattr(observer, "on_finished"):
            observer.on_finished(outputs)
    return DetectResult(run_config, sequence, front, truth_matrix, evaluation, metrics, out_path)


@dataclass(frozen=True)
class OptimizeResult:
    """What ``optimize`` returns: the graph solved (candidates included), its solution, figures."""

    graph: PoseGraph
    result: OptimizationResult
    metrics: dict[str, Any]
    ids: np.ndarray
    out: Path | None = None


def optimize(
    graph: str | Path | PoseGraph,
    *,
    robust: str | None = None,
    config: BackendConfig | Mapping | None = None,
    candidates: str | Path | None = None,
    incremental: bool | None = None,
    out: str | Path | None = None,
    overwrite: bool = False,
) -> OptimizeResult:
    """The back end alone on a pose graph (a file any ``read_pose_graph`` format, or a PoseGraph).

    Parameters
    ----------
    graph : path or PoseGraph
    robust : str, optional
        Robust option (``"pcm+NAME"`` allowed); default ``config``'s.
    config : BackendConfig or mapping of its fields, optional
    candidates : path, optional
        CSV of extra loop candidates (``eval.commands.optimize`` documents the format).
    incremental : bool, optional
        Solve with iSAM2; default ``config``'s.
    out : path, optional
        Folder for ``optimized.g2o``, ``trajectory.tum``, ``loops.csv``, ``metrics.json``.
    overwrite : bool
        Replace an existing folder as a whole.
    """
    from loopgraph.backend.solve import solve
    from loopgraph.frontend.config import config_from_mapping

    backend = (
        config if isinstance(config, BackendConfig) else config_from_mapping(BackendConfig, config, "backend")
    )
    changes: dict[str, Any] = {}
    if incremental is not None:
        changes["incremental"] = incremental
    if robust is not None:
        changes.update(robust=robust, rejection="none")
    elif incremental and not backend.incremental and config is None:
        changes["robust"] = None  # iSAM2's own default kernel
    backend = dataclasses.replace(backend, **changes) if changes else backend
    out_path = check_output_folder(out, overwrite) if out is not None else None
    if isinstance(graph, PoseGraph):
        pose_graph, ids = graph, np.arange(len(graph))
    else:
        from loopgraph.backend.candidates import vertex_ids
        from loopgraph.backend.graph_datasets import pose_graph_format, read_pose_graph

        file_format = pose_graph_format(graph)
        pose_graph = read_pose_graph(graph, file_format)
        # the other formats number their vertices 0 .. N-1 (their readers check or assume it)
        ids = vertex_ids(Path(graph)) if file_format == "g2o" else np.arange(len(pose_graph))
    if candidates is not None:
        from loopgraph.backend.candidates import read_candidates

        extra = read_candidates(Path(candidates), ids, pose_graph.dim)
        pose_graph = pose_graph.with_constraints(list(pose_graph.constraints) + extra)
    result = solve(pose_graph, backend)
    metrics = _optimize_metrics(pose_graph, result)
    if out_path is not None:
        with staged_folder(out_path, overwrite) as stage:
            _write_optimize_outputs(stage, pose_graph, result, ids, metrics)
    return OptimizeResult(pose_graph, result, metrics, ids, out_path)


def _optimize_metrics(graph: PoseGraph, result: OptimizationResult) -> dict[str, Any]:
    """``metrics.json`` of ``optimize``; an incremental solve adds its per-node update times."""
    metrics = {
        "robust": result.robust,
        "nodes": len(graph),
        "dim": 2 if graph.dim == 3 else 3,
        "loops": len(graph.loops),
        "loops_accepted": int(result.loop_accepted.sum()),
        "seconds": result.seconds,
        "iterations": result.iterations,
        "initial_error": result.initial_error,
        "final_error": result.final_error,
    }
    if result.step_seconds is not None and len(result.step_seconds):
        steps = result.step_seconds
        metrics.update(
            step_median_ms=float(np.median(steps) * 1e3),
            step_max_ms=float(np.max(steps) * 1e3),
            steps_seconds=float(steps.sum()),  # the node updates alone (``seconds`` adds the end)
        )
    return metrics


def _write_optimize_outputs(out: Path, graph: PoseGraph, result: OptimizationResult, ids: np.ndarray,
                            metrics: dict[str, Any]) -> None:  # fmt: skip
    from loopgraph.backend.g2o import write_g2o
    from loopgraph.eval.outputs import accepted_graph, write_loops_csv
    from loopgraph.eval.trajectory_io import trajectory_from_se2, write_tum

    write_g2o(accepted_graph(graph, result), out / "optimized.g2o", poses=result.poses)
    if graph.dim == 3:
        trajectory = trajectory_from_se2(graph.stamps, result.poses)
    else:
        trajectory = Trajectory(graph.stamps, result.poses)
    write_tum(out / "trajectory.tum", trajectory)
    write_loops_csv(out / "loops.csv", graph, result, ids=ids)
    atomic_write_text(out / "metrics.json", json_text(metrics, sort_keys=False))
