"""Write a processed run into its output folder and measure it.

Files (each written atomically, all of them only after the whole run succeeded; the caller
stages the folder, ``frontend.atomic.staged_folder``):
``trajectory_optimized.tum``, ``trajectory_odometry.tum``, ``trajectory_ground_truth.tum`` (when
the dataset has ground truth), ``loops.csv``, ``graph.g2o``,
``topology.graphml``, ``config.toml`` and ``metrics.json``.

An appearance-only run (no odometry, ``PipelineResult.appearance_only``) has no metric part: only
``topology.graphml``, ``config.toml`` and ``metrics.json`` (``APPEARANCE_ONLY_FILES``) are written.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from loopgraph.backend.g2o import measurement_text, write_g2o
from loopgraph.backend.pipeline import PipelineResult
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.backend.topology import write_graphml
from loopgraph.eval.config_io import json_text
from loopgraph.eval.loop_metrics import loop_pose_errors, loop_precision_recall, wrong_pose
from loopgraph.eval.metrics import ate
from loopgraph.eval.run_config import RunConfig, dumps_run_config
from loopgraph.eval.trajectory_io import trajectory_from_se2, write_tum
from loopgraph.frontend.atomic import atomic_write, atomic_write_text
from loopgraph.frontend.evidence.ds_filter import MASS_KEYS
from loopgraph.frontend.evidence.fusion import FUSION_KEYS
from loopgraph.frontend.types import Sequence

__all__ = [
    "APPEARANCE_ONLY_FILES",
    "OUTPUT_FILES",
    "LOOPS_HEADER",
    "accepted_graph",
    "evidence_columns",
    "run_metrics",
    "write_loops_csv",
    "write_outputs",
]

OUTPUT_FILES = {
    "trajectory_optimized": "trajectory_optimized.tum",
    "trajectory_odometry": "trajectory_odometry.tum",
    "trajectory_ground_truth": "trajectory_ground_truth.tum",
    "loops": "loops.csv",
    "graph": "graph.g2o",
    "topology": "topology.graphml",
    "config": "config.toml",
    "metrics": "metrics.json",
}


APPEARANCE_ONLY_FILES = ("topology", "config", "metrics")


def _pairs(hypotheses) -> np.ndarray:
    return np.asarray([(h.query, h.match) for h in hypotheses], dtype=int).reshape(-1, 2)


def run_metrics(sequence: Sequence, run: PipelineResult, loop_tolerance: int = 0) -> dict[str, Any]:
    """The figures of a run: counts, timing and, with ground truth, ATE and loop quality.

    ATE is the position RMSE after a rigid SE(2) alignment of the whole trajectory to the
    reference [m]. Loop precision and recall score the loops the *back end* kept
    (``loop_*``) and, separately, those the front end handed over (``frontend_loop_*``: after the
    filter when one ran, and then ``proposed_loop_*`` before it); a precision
    is None (``null``) when nothing was accepted. ``warnings`` lists what the user must know
    (optimization made the run worse; odometry that is the reference itself). With ground truth
    ``mu_odometry`` / ``mu_optimized`` are the Procrustes shape difference (Payá et al.,
    ``eval.procrustes``) of the places' representative positions against the truth.

    An appearance-only run reports counts and timing (``appearance_only: true``; its loops are the
    method's, scored against the loop truth when the dataset has one) and no metric figure.
    """
    if run.appearance_only:
        return _appearance_metrics(sequence, run, loop_tolerance)
    metrics: dict[str, Any] = {
        "frames": len(run.stamps),
        "seconds": round(run.timing["total"], 4),
        "seconds_frontend": round(run.timing["frontend"], 4),
        "seconds_backend": round(run.timing["backend"], 4),
        "loops_proposed": len(run.graph.loops),
        "loops_accepted": int(np.count_nonzero(run.result.loop_accepted)),
        "places": run.topology.graph.number_of_nodes(),
        "robust": run.result.robust,
    }
    warnings: list[str] = []
    if run.ground_truth is not None:
        reference = trajectory_from_se2(run.stamps, run.ground_truth)
        odo = ate(trajectory_from_se2(run.stamps, run.odometry), reference, align="se2")
        opt = ate(trajectory_from_se2(run.stamps, run.optimized), reference, align="se2")
        metrics["ate_rmse_odometry"] = odo.rmse
        metrics["ate_rmse_optimized"] = opt.rmse
        metrics["ate_ratio"] = opt.rmse / odo.rmse if odo.rmse > 0 else None
        metrics.update(_place_shape_differences(run))
        if opt.rmse > odo.rmse:
            warnings.append(
                f"optimization made the run worse than its odometry (ATE {opt.rmse:.3f} m after, "
                f"{odo.rmse:.3f} m before): check the accepted loops"
            )
    if run.ground_truth is not None and run.ground_truth.shape[-2:] == (3, 3):
        kept = [c for c, ok in zip(run.graph.loops, run.result.loop_accepted, strict=True) if ok]
        pairs = np.asarray([(c.j, c.i) for c in kept], dtype=int).reshape(-1, 2)
        poses = np.asarray([c.T_i_j for c in kept]).reshape(-1, 3, 3)
        wrong = wrong_pose(loop_pose_errors(pairs, poses, run.ground_truth))
        metrics["loop_wrong_pose"] = int(wrong.sum())
        metrics["loop_pose_precision"] = float(1.0 - wrong.mean()) if len(wrong) else None
    if sequence.loop_truth is not None:
        backend = loop_precision_recall(run.accepted_loops(), sequence.loop_truth, loop_tolerance)
        frontend = loop_precision_recall(_pairs(run.hypotheses), sequence.loop_truth, loop_tolerance)
        metrics["loop_precision"] = backend["precision"]
        metrics["loop_recall"] = backend["recall"]
        metrics["loop_true_positives"] = backend["true_positives"]
        metrics["loop_false_positives"] = backend["false_positives"]
        metrics["frontend_loop_precision"] = frontend["precision"]
        metrics["frontend_loop_recall"] = frontend["recall"]
        metrics["loop_tolerance_frames"] = loop_tolerance
    if run.heading_bias is not None:  # the back end took an odometry heading bias out
        metrics["heading_bias_rad_per_m"] = run.heading_bias.bias
        metrics["heading_bias_sigma_rad_per_m"] = run.heading_bias.sigma
        metrics["heading_bias_loops_fit"] = int(run.heading_bias.inliers.sum())
    if run.proposed is not None:  # a filter ran: what the method proposed, before it
        metrics["filter_loops_proposed"] = len(run.proposed)
        metrics["filter_loops_kept"] = len(run.hypotheses)
        if sequence.loop_truth is not None:
            before = loop_precision_recall(_pairs(run.proposed), sequence.loop_truth, loop_tolerance)
            metrics["proposed_loop_precision"] = before["precision"]
            metrics["proposed_loop_recall"] = before["recall"]
    if sequence.provenance.get("kind") == "carmen" and sequence.provenance.get("odometry") == "log":
        warnings.append(
            "odometry = log replays the log's corrected poses, which do not drift: the run measures "
            "nothing (use --odometry reference+noise or log-increments)"
        )
    metrics["warnings"] = warnings
    return metrics


def _place_shape_differences(run: PipelineResult) -> dict[str, float | None]:
    """Procrustes mu of the places' representative positions: odometry and optimised against the truth."""
    from loopgraph.backend.topology import planar_poses
    from loopgraph.eval.procrustes import shape_difference

    reps = np.array([rep for _, rep in run.topology.graph.nodes(data="representative")], dtype=int)
    if len(reps) < 3:
        return {"mu_odometry": None, "mu_optimized": None}
    truth = planar_poses(run.ground_truth[reps])[:, :2]
    out = {}
    for key, poses in (("mu_odometry", run.odometry), ("mu_optimized", run.optimized)):
        try:
            out[key] = shape_difference(truth, planar_poses(poses[reps])[:, :2], allow_reflection=False)
        except ValueError:  # every representative at one position
            out[key] = None
    return out


def _appearance_metrics(sequence: Sequence, run: PipelineResult, loop_tolerance: int) -> dict[str, Any]:
    metrics: dict[str, Any] = {
        "appearance_only": True,
        "frames": len(run.stamps),
        "seconds": round(run.timing["total"], 4),
        "seconds_frontend": round(run.timing["frontend"], 4),
        "loops_proposed": len(run.hypotheses),
        "loops_accepted": len(run.hypotheses),
        "places": run.topology.graph.number_of_nodes(),
        "robust": None,
    }
    if sequence.loop_truth is not None:
        scored = loop_precision_recall(_pairs(run.hypotheses), sequence.loop_truth, loop_tolerance)
        metrics["loop_precision"] = scored["precision"]
        metrics["loop_recall"] = scored["recall"]
        metrics["loop_true_positives"] = scored["true_positives"]
        metrics["loop_false_positives"] = scored["false_positives"]
        metrics["loop_tolerance_frames"] = loop_tolerance
    metrics["warnings"] = [
        "appearance-only run (no odometry): the topological map only, no trajectory, pose graph or ATE"
    ]
    return metrics


LOOPS_HEADER = "query,match,score,accepted,weight,residual,correct,measurement"


def write_loops_csv(
    path: Path,
    graph: PoseGraph,
    result: OptimizationResult,
    truth: np.ndarray | None = None,
    ids: np.ndarray | None = None,
    masses: Mapping[tuple[int, int], Mapping[str, float]] | None = None,
    columns: tuple[str, ...] = MASS_KEYS,
) -> None:
    """One row per loop candidate the back end saw: the ``loops.csv`` of ``process`` and ``optimize``.

    Columns: query (the loop's later node ``j``), match (its earlier node ``i``), score (the
    method's belief), accepted (the back end's decision: 1/0), weight (final robust weight),
    residual (Mahalanobis norm), ``correct`` (1/0 against the ground truth, empty without) and
    ``measurement`` (the loop's relative pose and information as a g2o edge writes them,
    space-separated: ``loopgraph optimize --candidates`` reads the file back).

    Parameters
    ----------
    graph : PoseGraph
    result : OptimizationResult
        Its solution (per-loop arrays in ``graph.loops`` order).
    truth : ndarray, shape (N, N), bool, optional
        Ground-truth loop matrix ``truth[query, match]``.
    ids : ndarray, shape (N,), int, optional
        Vertex id of each node (a g2o file's own numbering); default the node index.
    masses : mapping of (query, match) to mapping, optional
        The Dempster-Shafer filter's numbers per loop (``frontend.evidence.ds_filter.MASS_KEYS``):
        written as extra columns after the fixed ones, masses before and after evidence.
    columns : tuple of str
        The evidence keys written when ``masses`` is given (default ``MASS_KEYS``; see
        ``evidence_columns``); a loop without a key leaves its cell empty.
    """
    ids = np.arange(len(graph)) if ids is None else np.asarray(ids)
    with atomic_write(path) as out:
        out.write(LOOPS_HEADER + ("," + ",".join(columns) if masses is not None else "") + "\n")
        for k, c in enumerate(graph.loops):
            correct = "" if truth is None else str(int(truth[c.j, c.i]))
            out.write(
                f"{ids[c.j]},{ids[c.i]},{c.belief:.6f},{int(result.loop_accepted[k])},"
                f"{result.loop_weights[k]:.6f},{result.loop_residuals[k]:.6f},{correct},"
                f"{measurement_text(c)}"
            )
            if masses is not None:
                row = masses.get((int(c.j), int(c.i)), {})
                out.write("," + ",".join(f"{row[k]:.6f}" if k in row else "" for k in columns))
            out.write("\n")


def evidence_columns(run: PipelineResult) -> tuple[str, ...]:
    """The evidence columns of a run's ``loops.csv``: ``MASS_KEYS`` when the DS filter ran, and the
    ``FUSION_KEYS`` (fused masses, conflict) when the method fused evidence; empty otherwise."""
    columns = MASS_KEYS if run.filtered is not None else ()
    if any(FUSION_KEYS[0] in h.evidence for h in run.hypotheses):
        columns = (*columns, *FUSION_KEYS)
    return columns


def accepted_graph(graph: PoseGraph, result: OptimizationResult) -> PoseGraph:
    """``graph`` with the odometry and priors and only the loops the back end accepted."""
    accepted = iter(result.loop_accepted)
    return graph.with_constraints([c for c in graph.constraints if c.kind != "loop" or next(accepted)])


def write_outputs(
    out_dir: str | Path, sequence: Sequence, run: PipelineResult, config: RunConfig
) -> dict[str, Any]:
    """Write every output file into the existing folder ``out_dir``; return the metrics.

    ``config`` is the run's configuration: written as ``config.toml``; its
    ``outputs.loop_tolerance`` scores the loops.
    """
    out = Path(out_dir)
    metrics = run_metrics(sequence, run, config.outputs.loop_tolerance)
    files = {name: out / filename for name, filename in OUTPUT_FILES.items()}
    if run.appearance_only:
        write_graphml(run.topology, files["topology"])
        atomic_write_text(files["config"], dumps_run_config(config))
        atomic_write_text(files["metrics"], json_text(metrics))
        return metrics
    if run.ground_truth is not None:
        write_tum(files["trajectory_ground_truth"], trajectory_from_se2(run.stamps, run.ground_truth))
    write_tum(files["trajectory_optimized"], trajectory_from_se2(run.stamps, run.optimized))
    write_tum(files["trajectory_odometry"], trajectory_from_se2(run.stamps, run.odometry))
    columns = evidence_columns(run)
    masses = {(h.query, h.match): h.evidence for h in run.hypotheses} if columns else None
    write_loops_csv(
        files["loops"], run.graph, run.result, sequence.loop_truth, masses=masses, columns=columns
    )
    write_g2o(accepted_graph(run.graph, run.result), files["graph"], poses=run.optimized)
    write_graphml(run.topology, files["topology"])
    atomic_write_text(files["config"], dumps_run_config(config))
    atomic_write_text(files["metrics"], json_text(metrics))
    return metrics
