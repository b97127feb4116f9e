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
(``eval.outputs.write_loops_csv``'s columns per loop candidate: query = the edge's second vertex,
match = its first, as vertex ids of the input) and
``metrics.json`` (``seconds``, ``loops_accepted`` and the solve's other figures).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
from pathlib import Path

import numpy as np

from loopgraph.backend.config import BATCH_DEFAULT, INCREMENTAL_DEFAULT, ROBUST_OPTIONS, BackendConfig

__all__ = ["register", "run", "read_candidates", "vertex_ids"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    cmd = subparsers.add_parser("optimize", help="optimise a g2o pose graph with a robust back end")
    cmd.add_argument("graph", type=Path, help="2D or 3D pose graph: g2o, TORO, EDGE3 or City10000 text")
    cmd.add_argument(
        "--robust",
        default=None,
        help=f"robust option: {', '.join(ROBUST_OPTIONS)} (default {BATCH_DEFAULT}, "
        f"{INCREMENTAL_DEFAULT} with --incremental)",
    )
    cmd.add_argument("--out", required=True, type=Path, help="output folder (must be empty or new)")
    cmd.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    cmd.add_argument(
        "--config", type=Path, default=None, help="TOML with a [backend] table (every solver option)"
    )
    cmd.add_argument("--candidates", type=Path, default=None, help="CSV of extra loop candidates")
    cmd.add_argument("--incremental", action="store_true", help="solve node by node with iSAM2")
    cmd.add_argument(
        "--max-iterations", type=int, default=None, help="Levenberg-Marquardt iteration limit (100)"
    )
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


def run(args: argparse.Namespace) -> int:
    """Optimise one pose graph into an output folder."""
    from loopgraph.eval.api import optimize
    from loopgraph.eval.config_io import read_toml
    from loopgraph.frontend.config import ConfigError, config_from_mapping
    from loopgraph.frontend.errors import DataError

    config = None
    if args.config is not None:
        tables = read_toml(args.config)
        unknown = sorted(set(tables) - {"backend"})
        if unknown:
            raise DataError(
                args.config, f"unknown table(s) {', '.join(unknown)}; optimize reads [backend] only"
            )
        try:
            config = config_from_mapping(BackendConfig, tables.get("backend", {}), "backend")
        except ConfigError as exc:
            raise DataError(args.config, str(exc)) from None
    if args.max_iterations is not None:
        config = dataclasses.replace(config or BackendConfig(), max_iterations=args.max_iterations)
    result = optimize(
        args.graph,
        robust=args.robust,
        config=config,
        candidates=args.candidates,
        incremental=True if args.incremental else None,
        out=args.out,
        overwrite=args.overwrite,
    )
    print(f"outputs: {result.out.resolve()}")
    for key in ("nodes", "loops", "loops_accepted", "seconds", "final_error"):
        print(f"  {key:16s} {result.metrics[key]}")
    return 0
