"""``loopgraph optimize``: the back end alone on a pose graph.

The graph is a g2o file (2D or 3D), or one of the other formats of
``backend.graph_datasets.read_pose_graph`` (TORO 2-D ``VERTEX2``/``EDGE2``, ``EDGE3`` lines as in
gtsam's sphere2500, gtsam's City10000 text), told apart by their tags. Edges between consecutive
vertices are odometry, all others loop candidates. ``--candidates CSV`` adds loop candidates on
top: g2o edge fields per line, or a run's own ``loops.csv`` (``backend.candidates`` documents both).

Writes into ``--out``: ``optimized.g2o`` (the optimised poses with the odometry and the
accepted loops), ``trajectory.tum`` (node k at stamp k [s]; 2D lifted to z = 0), ``loops.csv``
(``eval.outputs.write_loops_csv``'s columns per loop candidate: query = the edge's second vertex,
match = its first, as vertex ids of the input) and
``metrics.json`` (``seconds``, ``loops_accepted`` and the solve's other figures).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from loopgraph.backend.config import BATCH_DEFAULT, INCREMENTAL_DEFAULT, ROBUST_OPTIONS, BackendConfig

__all__ = ["register", "run"]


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
