"""The before/after-closure report of one or several ``loopgraph process`` runs.

A run folder (see ``eval.outputs``) holds ``trajectory_odometry.tum`` (before closure),
``trajectory_optimized.tum`` (after), ``loops.csv``, ``metrics.json`` and ``graph.g2o``; the
reference is ``trajectory_ground_truth.tum`` in the folder or a file given by the caller.
All trajectories of a run share its stamps (one pose per frame), so no time association is
needed. Errors are measured after a planar SE(2) alignment, as ``eval.outputs.run_metrics``.

The report (``report.md`` plus PNG figures) gives, per run: ATE before and after, translation
drift per segment length, drift at every accepted revisit, loop precision / recall over the
score, the effect of each accepted loop by leave-one-out re-optimization, and an explicit
warning when the optimized trajectory is worse than odometry. Several runs share one table.

Leave-one-out re-solves the graph of ``graph.g2o`` restricted to the accepted loops, with the
run's own robust option (``metrics.json``'s ``robust``; ``"none"`` when unknown) and odometry as
the initial estimate, once with all of them and once
without each of the ``LEAVE_ONE_OUT_MAX`` loops of largest weight (the cost is one solve per
loop). The change a loop caused is ``ATE(all) - ATE(without it)``: negative when it helped.
"""

from __future__ import annotations

import csv
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from loopgraph.eval import alignment, association, metrics
from loopgraph.eval.kitti_drift import KITTI_LENGTHS, kitti_drift
from loopgraph.eval.loop_metrics import pr_from_labels
from loopgraph.eval.trajectory_io import read_tum
from loopgraph.frontend.atomic import atomic_write_text
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import Trajectory

__all__ = [
    "LEAVE_ONE_OUT_MAX",
    "RunData",
    "RunReport",
    "load_run",
    "segment_lengths",
    "leave_one_out",
    "analyse_run",
    "write_report",
]

log = logging.getLogger(__name__)

LEAVE_ONE_OUT_MAX = 30
_ALIGN = "se2"


@dataclass(frozen=True)
class RunData:
    """What a run folder holds.

    Attributes
    ----------
    name : str
        The folder name.
    folder : Path
    odometry, optimized : Trajectory
        Before and after closure, N poses each.
    reference : Trajectory or None
        Ground truth with the same N poses, if known.
    loops : dict of str to ndarray
        ``loops.csv`` columns (query, match: int; score, weight, residual: float; accepted: bool;
        correct: float, NaN where unknown), shape (L,) each.
    metrics : dict
        ``metrics.json`` (empty when absent).
    """

    name: str
    folder: Path
    odometry: Trajectory
    optimized: Trajectory
    reference: Trajectory | None
    loops: dict
    metrics: dict


def _read_loops(path: Path) -> dict:
    columns = {k: [] for k in ("query", "match", "score", "accepted", "weight", "residual", "correct")}
    if path.is_file():
        with path.open(encoding="utf-8", newline="") as handle:
            reader = csv.DictReader(handle)
            for row in reader:
                try:
                    for key in columns:
                        value = row.get(key, "")
                        columns[key].append(float(value) if value not in ("", None) else np.nan)
                except ValueError as exc:
                    raise DataError(path, f"bad row: {exc}", reader.line_num) from None
    out = {k: np.array(v, dtype=np.float64) for k, v in columns.items()}
    out["query"] = out["query"].astype(np.int64)
    out["match"] = out["match"].astype(np.int64)
    out["accepted"] = out["accepted"] == 1
    return out


def load_run(folder: str | Path, reference: str | Path | None = None) -> RunData:
    """Read a run folder; ``reference`` (a TUM file) overrides ``trajectory_ground_truth.tum``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(folder, "run folder not found")
    odometry = read_tum(folder / "trajectory_odometry.tum")
    optimized = read_tum(folder / "trajectory_optimized.tum")
    if len(odometry) != len(optimized):
        raise DataError(folder, f"odometry has {len(odometry)} poses, optimized {len(optimized)}")
    ref_path = Path(reference) if reference is not None else folder / "trajectory_ground_truth.tum"
    ref = None
    if reference is not None or ref_path.is_file():
        ref = read_tum(ref_path)
        if len(ref) != len(optimized):
            # A reference of another length is matched by time stamp.
            optimized, ref_o = association.associate(optimized, ref, max_diff=0.01)
            odometry, ref = association.associate(odometry, ref_o, max_diff=0.01)
    metrics_path = folder / "metrics.json"
    run_metrics = json.loads(metrics_path.read_text(encoding="utf-8")) if metrics_path.is_file() else {}
    return RunData(
        folder.name, folder, odometry, optimized, ref, _read_loops(folder / "loops.csv"), run_metrics
    )


def segment_lengths(path_length: float) -> tuple[float, ...]:
    """KITTI's 100 … 800 m when the run is long enough, else 8 lengths up to half the path [m]."""
    if path_length >= 1600.0:
        return KITTI_LENGTHS
    step = path_length / 16.0
    return tuple(float(f"{step * k:.3g}") for k in range(1, 9)) if step > 0 else ()


def _planar(poses: np.ndarray) -> np.ndarray:
    """SE(2) (N, 3, 3) from SE(3) poses (N, 4, 4) on the plane (x, y, yaw)."""
    out = np.tile(np.eye(3), (len(poses), 1, 1))
    out[:, :2, :2] = poses[:, :2, :2]
    out[:, :2, 2] = poses[:, :2, 3]
    return out


def leave_one_out(run: RunData, limit: int = LEAVE_ONE_OUT_MAX) -> list[dict]:
    """ATE change each accepted loop caused, by re-optimising without it (see the module doc).

    Returns
    -------
    list of dict
        ``query``, ``match``, ``weight``, ``ate_with`` [m], ``ate_without`` [m], ``change`` [m]
        (``ate_with - ate_without``), for at most ``limit`` loops of largest weight; empty
        without a reference, a ``graph.g2o`` or accepted loops.
    """
    from loopgraph.backend.g2o import read_g2o
    from loopgraph.backend.solve import solve_robust

    robust = str(run.metrics.get("robust", "none"))

    graph_path = run.folder / "graph.g2o"
    accepted = np.nonzero(run.loops["accepted"])[0]
    if run.reference is None or not graph_path.is_file() or len(accepted) == 0:
        return []
    graph = read_g2o(graph_path)
    if len(graph) != len(run.odometry):
        log.warning(
            "%s: graph has %d nodes, trajectory %d poses; no leave-one-out",
            run.name,
            len(graph),
            len(run.odometry),
        )
        return []
    keep = {(int(run.loops["match"][k]), int(run.loops["query"][k])) for k in accepted}
    odometry = [c for c in graph.constraints if c.kind != "loop"]
    loops = [c for c in graph.loops if (c.i, c.j) in keep or (c.j, c.i) in keep]
    initial = _planar(run.odometry.poses) if graph.dim == 3 else run.odometry.poses
    base = type(graph)(initial, tuple(odometry + loops), graph.stamps)

    def ate_of(constraints) -> float:
        poses = solve_robust(base.with_constraints(constraints), robust).poses
        traj = Trajectory(run.odometry.stamps, _lift(poses))
        return metrics.ate(traj, run.reference, _ALIGN).rmse

    weight_of = {
        (int(run.loops["match"][k]), int(run.loops["query"][k])): run.loops["weight"][k] for k in accepted
    }
    ranked = sorted(loops, key=lambda c: -weight_of.get((c.i, c.j), weight_of.get((c.j, c.i), 0.0)))[:limit]
    ate_all = ate_of(odometry + loops)
    rows = []
    for c in ranked:
        without = ate_of(odometry + [d for d in loops if d is not c])
        rows.append(
            {
                "query": max(c.i, c.j),
                "match": min(c.i, c.j),
                "weight": float(weight_of.get((c.i, c.j), weight_of.get((c.j, c.i), np.nan))),
                "ate_with": ate_all,
                "ate_without": without,
                "change": ate_all - without,
            }
        )
    return rows


def _lift(poses: np.ndarray) -> np.ndarray:
    if poses.shape[1:] == (4, 4):
        return poses
    from loopgraph.frontend.geometry import se2_to_se3

    return se2_to_se3(poses)


@dataclass(frozen=True)
class RunReport:
    """Figures of one run (see ``analyse_run``); ``figures`` maps a figure name to its PNG path."""

    run: RunData
    summary: dict
    drift: dict
    revisits: dict
    pr: dict | None
    loo: list
    figures: dict
    worse_than_odometry: bool


def analyse_run(run: RunData, out_dir: Path, loo_limit: int = LEAVE_ONE_OUT_MAX) -> RunReport:
    """Compute a run's figures and draw its PNGs into ``out_dir`` (named ``<run>_<figure>.png``)."""
    from loopgraph.eval import plots

    accepted = np.stack([run.loops["query"], run.loops["match"]], 1)[run.loops["accepted"]]
    rejected = np.stack([run.loops["query"], run.loops["match"]], 1)[~run.loops["accepted"]]
    summary = {
        "poses": len(run.optimized),
        "loops_proposed": len(run.loops["query"]),
        "loops_accepted": int(run.loops["accepted"].sum()),
    }
    figures: dict[str, Path] = {}
    drift, revisits, pr, loo, worse = {}, {}, None, [], False
    curves = {"odometry": run.odometry, "optimized": run.optimized}
    xy = {k: t.positions[:, :2] for k, t in curves.items()}
    if run.reference is not None:
        ref = run.reference
        xy = {
            "reference": ref.positions[:, :2],
            **{k: alignment.align(t, ref, _ALIGN).positions[:, :2] for k, t in curves.items()},
        }
        ates = {k: metrics.ate(t, ref, _ALIGN) for k, t in curves.items()}
        summary.update({f"ate_rmse_{k}": v.rmse for k, v in ates.items()})
        worse = ates["optimized"].rmse > ates["odometry"].rmse
        dist = metrics.path_distances(ref)
        lengths = segment_lengths(float(dist[-1]))
        drift = {"lengths": lengths}
        for k, t in curves.items():
            d = kitti_drift(alignment.align(t, ref, _ALIGN), ref, lengths, step=1)
            drift[k] = [d["per_length"].get(float(v), {}).get("t_err_percent", np.nan) for v in lengths]
            summary[f"drift_percent_{k}"] = d["t_err_percent"]
        for k, t in curves.items():
            revisits[k] = metrics.revisit_drift(t, ref, accepted)
        if len(accepted):
            summary.update(
                {f"revisit_drift_mean_{k}": float(v.translation.mean()) for k, v in revisits.items()}
            )
        errors = {k: metrics.position_errors(t, ref, _ALIGN) for k, t in curves.items()}
        figures["error"] = plots.plot_error_along_path(
            out_dir / f"{run.name}_error.png", f"{run.name}: error along the path", dist, errors
        )
        if lengths:
            figures["drift"] = plots.plot_segment_drift(
                out_dir / f"{run.name}_drift.png",
                f"{run.name}: drift per segment",
                lengths,
                {k: drift[k] for k in curves},
            )
        loo = leave_one_out(run, loo_limit)
    aligned_opt = xy["optimized"]
    figures["trajectories"] = plots.plot_trajectories(
        out_dir / f"{run.name}_trajectories.png",
        f"{run.name}: trajectories and loops",
        xy,
        loops=accepted,
        loop_positions=aligned_opt,
        rejected=rejected,
    )
    labelled = ~np.isnan(run.loops["correct"])
    if np.any(labelled):
        pr = pr_from_labels(run.loops["score"][labelled], run.loops["correct"][labelled] == 1)
        summary["loop_pr_auc"] = pr["auc"]
        summary["loop_recall_at_100_precision"] = pr["recall_at_100_precision"]
        figures["pr"] = plots.plot_pr_curve(
            out_dir / f"{run.name}_pr.png",
            f"{run.name}: loop candidates",
            {run.name: (pr["recall"], pr["precision"])},
        )
    return RunReport(run, summary, drift, revisits, pr, loo, figures, worse)


def _fmt(value) -> str:
    if isinstance(value, float | np.floating):
        return "—" if np.isnan(value) else f"{value:.4g}"
    return str(value)


_TABLE_KEYS = (
    ("poses", "poses"),
    ("loops_proposed", "loops proposed"),
    ("loops_accepted", "loops accepted"),
    ("ate_rmse_odometry", "ATE RMSE odometry [m]"),
    ("ate_rmse_optimized", "ATE RMSE optimized [m]"),
    ("drift_percent_odometry", "drift odometry [%]"),
    ("drift_percent_optimized", "drift optimized [%]"),
    ("revisit_drift_mean_odometry", "revisit drift odometry [m]"),
    ("revisit_drift_mean_optimized", "revisit drift optimized [m]"),
    ("loop_pr_auc", "front-end candidate scores: PR AUC"),
    ("loop_recall_at_100_precision", "front-end candidate scores: recall @100 % precision"),
)


def _markdown(reports: list[RunReport], out_dir: Path) -> str:
    lines = ["# Before / after loop closure", ""]
    for r in reports:
        if r.worse_than_odometry:
            lines += [
                f"> **WARNING: optimization made run `{r.run.name}` worse than odometry** "
                f"(ATE RMSE {r.summary['ate_rmse_optimized']:.4g} m after vs "
                f"{r.summary['ate_rmse_odometry']:.4g} m before).",
                "",
            ]
        if r.run.reference is None:
            lines += [
                f"> run `{r.run.name}` has no reference trajectory: no error figures "
                "(pass `--reference FILE.tum`).",
                "",
            ]
    lines += [
        "| figure | " + " | ".join(f"`{r.run.name}`" for r in reports) + " |",
        "|---|" + "---|" * len(reports),
    ]
    for key, label in _TABLE_KEYS:
        if any(key in r.summary for r in reports):
            lines.append(
                f"| {label} | " + " | ".join(_fmt(r.summary.get(key, np.nan)) for r in reports) + " |"
            )
    lines += [
        "",
        f"Errors after a planar SE(2) alignment to the reference. Leave-one-out: the "
        f"{LEAVE_ONE_OUT_MAX} accepted loops of largest weight, each run re-solved with its own robust "
        "option. The PR rows score the front end's candidate scores (every candidate the back end saw), "
        "not the back end's decisions.",
        "",
    ]
    for r in reports:
        lines += [f"## {r.run.name}", ""]
        for name, path in r.figures.items():
            lines += [f"![{name}]({path.relative_to(out_dir).as_posix()})", ""]
        if r.drift:
            lines += [
                "| segment [m] | " + " | ".join(_fmt(v) for v in r.drift["lengths"]) + " |",
                "|---|" + "---|" * len(r.drift["lengths"]),
            ]
            for k in ("odometry", "optimized"):
                lines.append(f"| drift {k} [%] | " + " | ".join(_fmt(v) for v in r.drift[k]) + " |")
            lines.append("")
        if r.loo:
            lines += [
                "Effect of each accepted loop (ATE change it caused; negative = it helped):",
                "",
                "| query | match | weight | ATE without [m] | change [m] |",
                "|---|---|---|---|---|",
            ]
            lines += [
                f"| {x['query']} | {x['match']} | {_fmt(x['weight'])} | {_fmt(x['ate_without'])} | "
                f"{x['change']:+.4g} |"
                for x in r.loo
            ]
            lines.append("")
        rev = r.revisits.get("optimized")
        if rev is not None and len(rev.pairs):
            odo = r.revisits["odometry"]
            lines += [
                "Drift at each accepted revisit (translation error of T_match_query) [m]:",
                "",
                "| query | match | travelled [m] | odometry | optimized |",
                "|---|---|---|---|---|",
            ]
            lines += [
                f"| {q} | {m} | {_fmt(d)} | {_fmt(a)} | {_fmt(b)} |"
                for (q, m), d, a, b in zip(
                    rev.pairs, rev.distance, odo.translation, rev.translation, strict=True
                )
            ]
            lines.append("")
    return "\n".join(lines) + "\n"


def write_report(
    folders: list[str | Path],
    out_dir: str | Path,
    reference: str | Path | None = None,
    loo_limit: int = LEAVE_ONE_OUT_MAX,
) -> tuple[Path, list[RunReport]]:
    """Write ``report.md`` and the figures of the runs into ``out_dir`` (created if needed).

    Returns
    -------
    (Path, list of RunReport)
        The report file and the per-run figures.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = [load_run(f, reference) for f in folders]
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ValueError(f"run folders must have distinct names, got {names}")
    reports = [analyse_run(r, out, loo_limit) for r in runs]
    for r in reports:
        if r.worse_than_odometry:
            log.warning("optimization made run %s worse than odometry", r.run.name)
    path = out / "report.md"
    atomic_write_text(path, _markdown(reports, out))
    return path, reports
