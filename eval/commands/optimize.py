"""``loopgraph optimize``: the back end alone on a pose graph.

The graph is a g2o file (2D or 3D), or one of the other formats of
``backend.graph_datasets.read_pose_graph`` (TORO 2-D ``VERTEX2``/``EDGE2``, ``EDGE3`` lines as in
gtsam's sphere2500, gtsam's City10000 text), told apart by their tags. Edges between consecutive
vertices are odometry, all others loop candidates. ``--candidates CSV`` adds loop candidates on top, one per
line: the numeric fields of a g2o edge line after its tag (vertex ids, relative pose, upper
triangle of the information in g2o order), optionally followed by a belief in [0, 1]::

    i,j,dx,dy,dtheta,I11,I12,I13,I22,I23,I33[,belief]               (2D)
    i,j,x,y,z,qx,qy,qz,qw,<21 information values>[,belief]           (3D)

A first line that does not start with a number is a header; ``#`` lines are comments.

Writes into ``--out``: ``optimized.g2o`` (the optimised poses with the odometry and the
accepted loops), ``trajectory.tum`` (node k at stamp k [s]; 2D lifted to z = 0), ``loops.csv``
(``i,j,accepted,weight,residual`` per loop candidate, vertex ids of the input) and
``metrics.json`` (``seconds``, ``loops_accepted`` and the solve's other figures).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path

import numpy as np

__all__ = ["register", "run", "read_candidates", "vertex_ids"]

BATCH_DEFAULT = "gnc"
INCREMENTAL_DEFAULT = "cauchy"
"""iSAM2's default kernel (GNC has no incremental form). Measured with seed 0 (``python
scripts/bench_robust.py --out DIR --graphs city10000 --levels 0 --isam-kernels cauchy dcs``; intel
with ``--levels 1000``): on gtsam's City10000 without outliers Cauchy reaches ATE 0.041 m (recall
0.9996) where DCS switches 93 % of the correct loops off (ATE 23.1 m: each loop's first residual,
after the drift since the last loop, is far above Phi = 1); on intel + 1000 random wrong loops
Cauchy gives 0.855 m and DCS 0.006 m (precision 1.0 both). Cauchy
degrades, DCS can fail outright, so Cauchy is the default."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    cmd = subparsers.add_parser("optimize", help="optimise a g2o pose graph with a robust back end")
    cmd.add_argument("graph", type=Path, help="2D or 3D pose graph: g2o, TORO, EDGE3 or City10000 text")
    cmd.add_argument(
        "--robust",
        default=None,
        help=f"robust option (default {BATCH_DEFAULT}, {INCREMENTAL_DEFAULT} with --incremental)",
    )
    cmd.add_argument("--out", required=True, type=Path, help="output folder")
    cmd.add_argument("--candidates", type=Path, default=None, help="CSV of extra loop candidates")
    cmd.add_argument("--incremental", action="store_true", help="solve node by node with iSAM2")
    cmd.add_argument("--max-iterations", type=int, default=100, help="Levenberg-Marquardt iteration limit")
    cmd.set_defaults(handler=run)


def vertex_ids(path: Path) -> np.ndarray:
    """Sorted vertex ids of a g2o file, shape (N,): node k of ``read_g2o`` is vertex ``ids[k]``."""
    ids = [
        int(line.split()[1])
        for line in path.read_text(encoding="utf-8").splitlines()
        if line.startswith("VERTEX_")
    ]
    return np.array(sorted(ids), dtype=int)


def _candidate(values: np.ndarray, dim: int, index: dict[int, int], path: Path, line: int):
    from loopgraph.backend.g2o import information_from_upper
    from loopgraph.backend.pose_graph import Constraint
    from loopgraph.frontend.errors import DataError
    from loopgraph.frontend.geometry import quat_to_rotation, se2, se3

    n_pose, n_info = (3, 6) if dim == 3 else (7, 21)
    if len(values) not in (2 + n_pose + n_info, 3 + n_pose + n_info):
        raise DataError(
            path, f"expected {2 + n_pose + n_info} or {3 + n_pose + n_info} fields, got {len(values)}", line
        )
    ids = (int(values[0]), int(values[1]))
    if any(v not in index for v in ids) or ids[0] == ids[1]:
        raise DataError(path, f"candidate {ids[0]}-{ids[1]} refers to an unknown vertex or to itself", line)
    pose = values[2 : 2 + n_pose]
    info = information_from_upper(values[2 + n_pose : 2 + n_pose + n_info], dim, translation_first=dim == 6)
    T = se2(*pose) if dim == 3 else se3(quat_to_rotation(pose[3:]), pose[:3])
    belief = float(values[2 + n_pose + n_info]) if len(values) > 2 + n_pose + n_info else 1.0
    try:
        return Constraint(index[ids[0]], index[ids[1]], T, info, "loop", "candidates", belief)
    except ValueError as exc:
        raise DataError(path, str(exc), line) from None


def read_candidates(path: Path, ids: np.ndarray, dim: int) -> list:
    """Loop candidates of a CSV file as ``Constraint``s on node indices (see the module docstring).

    Parameters
    ----------
    path : Path
        The CSV file.
    ids : ndarray, shape (N,)
        Sorted vertex ids of the graph (``vertex_ids``).
    dim : int
        Tangent dimension of the graph: 3 (SE(2)) or 6 (SE(3)).
    """
    from loopgraph.frontend.errors import DataError

    index = {int(v): k for k, v in enumerate(ids)}
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(path, f"cannot read candidates: {exc}") from None
    constraints = []
    for number, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        fields = [f.strip() for f in row if f.strip()]
        if not fields or fields[0].startswith("#"):
            continue
        try:
            values = np.array([float(f) for f in fields])
        except ValueError:
            if not constraints and number == 1:
                continue  # header
            raise DataError(path, f"not a number in {','.join(fields)!r}", number) from None
        if not np.all(np.isfinite(values)):
            raise DataError(path, "NaN or infinite value", number)
        constraints.append(_candidate(values, dim, index, path, number))
    return constraints


def _write_outputs(out: Path, graph, result, ids: np.ndarray) -> dict:
    from loopgraph.backend.g2o import write_g2o
    from loopgraph.eval.trajectory_io import trajectory_from_se2, write_tum
    from loopgraph.frontend.atomic import atomic_write, atomic_write_text
    from loopgraph.frontend.types import Trajectory

    loops = graph.loops
    accepted = iter(result.loop_accepted)
    kept = [c for c in graph.constraints if c.kind != "loop" or next(accepted)]
    write_g2o(graph.with_constraints(kept), out / "optimized.g2o", poses=result.poses)
    if graph.dim == 3:
        trajectory = trajectory_from_se2(graph.stamps, result.poses)
    else:
        trajectory = Trajectory(graph.stamps, result.poses)
    write_tum(out / "trajectory.tum", trajectory)
    with atomic_write(out / "loops.csv", "w") as handle:
        handle.write("i,j,accepted,weight,residual\n")
        for c, ok, w, r in zip(
            loops, result.loop_accepted, result.loop_weights, result.loop_residuals, strict=True
        ):
            handle.write(f"{ids[c.i]},{ids[c.j]},{int(ok)},{w:.6g},{r:.6g}\n")
    metrics = {
        "robust": result.robust,
        "nodes": len(graph),
        "dim": 2 if graph.dim == 3 else 3,
        "loops": len(loops),
        "loops_accepted": int(result.loop_accepted.sum()),
        "seconds": result.seconds,
        "iterations": result.iterations,
        "initial_error": result.initial_error,
        "final_error": result.final_error,
    }
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    return metrics


def run(args: argparse.Namespace) -> int:
    """Optimise one pose graph into an output folder."""
    from loopgraph.backend.graph_datasets import pose_graph_format, read_pose_graph
    from loopgraph.backend.gtsam_adapter import ROBUST_OPTIONS, optimize, optimize_incremental

    robust = args.robust or (INCREMENTAL_DEFAULT if args.incremental else BATCH_DEFAULT)
    if robust not in ROBUST_OPTIONS:
        raise ValueError(f"unknown robust option {robust!r}; choose one of {', '.join(ROBUST_OPTIONS)}")
    file_format = pose_graph_format(args.graph)
    graph = read_pose_graph(args.graph, file_format)
    # the other formats number their vertices 0 .. N-1 (their readers check or assume it)
    ids = vertex_ids(args.graph) if file_format == "g2o" else np.arange(len(graph))
    if args.candidates is not None:
        extra = read_candidates(args.candidates, ids, graph.dim)
        graph = graph.with_constraints(list(graph.constraints) + extra)
    if args.incremental:
        result, _ = optimize_incremental(graph, robust)
    else:
        result = optimize(graph, robust, max_iterations=args.max_iterations)
    args.out.mkdir(parents=True, exist_ok=True)
    metrics = _write_outputs(args.out, graph, result, ids)
    print(f"outputs: {args.out.resolve()}")
    for key in ("nodes", "loops", "loops_accepted", "seconds", "final_error"):
        print(f"  {key:16s} {metrics[key]}")
    return 0
