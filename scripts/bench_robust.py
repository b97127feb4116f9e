"""Outlier benchmark of the robust back end: graphs x added wrong loops x robust options x seeds.

A thin command line over the sweep (``loopgraph.eval.sweep``): the flags choose values of the
axes of ``scripts/sweeps/robust.toml``, the spec so made is written to ``OUT/bench_robust.toml``
(``loopgraph sweep OUT/bench_robust.toml --out OUT`` runs the same cells) and run on a local Dask
cluster (``--workers``), an existing one (``--scheduler``) or in this process (``--serial``).
Every cell is one ``optimize`` cell of the sweep, kept in ``OUT/cells`` (resumable: a cell done
with the same configuration and code is not run again); cells of earlier runs into the same
``OUT`` stay on the page, so runs of different graphs, kinds or options make one page. The page
is ``OUT/robust/bench_robust.md`` / ``.json`` / ``.png`` (``eval.benchmarking.robust_report``,
through ``eval.sweep.benchmark_reports``); ``OUT/results.csv`` and ``OUT/report.md`` are those
of the last spec run.

Metrics: ATE (rigid Umeyama alignment of positions, RMSE [m]) against the ground truth, or
against the outlier-free least-squares solve where a graph has none (intel); the ratio to the
outlier-free least-squares ATE; precision and recall of loop acceptance (a correct loop is one
of the graph's own loops, a wrong one a planted outlier; precision is 1 when nothing is
accepted); solve time [s], PCM included (each ``pcm+`` cell runs PCM itself).

iSAM2: ``--isam-kernels K ...`` solves the chosen graphs, levels and seeds incrementally with each
option K instead of the batch grid (the spec's ``[backend] incremental = true``): per-node update
times, and each beside its batch cell when one is on the page. ``--isam`` adds city10000 solved
with the incremental default, batch and iSAM2 side by side (``"backend.incremental" = [false,
true]``). Cells cached by the script before it ran on the sweep (``OUT/cells/cell_*.json``) are
not read: they are run again.

Usage::

    python scripts/bench_robust.py --out bench_out --graphs manhattan --levels 0 1000 --seeds 0
"""

from __future__ import annotations

import os

# One BLAS thread, as the figures say (must precede the numpy import; the workers get it too).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from loopgraph.backend.config import INCREMENTAL_DEFAULT, INCREMENTAL_OPTIONS, ROBUST_OPTIONS  # noqa: E402
from loopgraph.backend.graph_datasets import BENCHMARK_GRAPHS  # noqa: E402
from loopgraph.eval.benchmarking.wrong_loops import OUTLIER_KINDS  # noqa: E402
from loopgraph.eval.config_io import read_toml  # noqa: E402
from loopgraph.eval.sweep.spec import with_changes, write_spec  # noqa: E402
from loopgraph.frontend.errors import DataError  # noqa: E402

__all__ = ["GRAPHS", "SPEC", "main", "robust_tables"]

SPEC = Path(__file__).resolve().parent / "sweeps" / "robust.toml"
"""The benchmark's grid; the flags' defaults are its values."""
GRAPHS = BENCHMARK_GRAPHS


def robust_tables(
    base: dict,
    *,
    graphs: list[str] | None = None,
    levels: list[int] | None = None,
    seeds: list[int] | None = None,
    options: list[str] | None = None,
    kind: str | None = None,
    time_limit: float | None = None,
    incremental: bool = False,
) -> dict:
    """``base`` (``robust.toml``'s tables) with the chosen values of its axes (None: as in ``base``).

    ``incremental``: the options are solved with iSAM2 (``[backend] incremental = true``).
    """
    return with_changes(
        base,
        {
            ("sweep", "datasets"): graphs,
            ("sweep", "methods"): options,
            ("sweep", "seeds"): seeds,
            ("sweep", "grid", "outliers.count"): levels,
            ("sweep", "time_limit"): time_limit,
            ("outliers", "kind"): kind,
            ("backend", "incremental"): True if incremental else None,
        },
    )


def isam_tables(base: dict, time_limit: float | None = None) -> dict:
    """``--isam``: city10000 without wrong loops, the incremental default batch and iSAM2."""
    tables = robust_tables(base, graphs=["city10000"], levels=[0], seeds=[0], time_limit=time_limit)
    changes = {
        ("sweep", "methods"): [INCREMENTAL_DEFAULT],
        ("sweep", "grid", "backend.incremental"): [False, True],
    }
    return with_changes(tables, changes)


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) the benchmark; see the module docstring."""
    from loopgraph.eval.commands.sweep import add_run_arguments, run_spec

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    parser.add_argument("--data-root", type=Path, default=None, help="data root (default $LOOPGRAPH_DATA)")
    parser.add_argument("--graphs", nargs="+", default=None, choices=GRAPHS, help="default: the spec's")
    parser.add_argument("--levels", nargs="+", type=int, default=None, help="wrong loops added")
    parser.add_argument("--seeds", nargs="+", type=int, default=None)
    parser.add_argument("--options", nargs="+", default=None, choices=ROBUST_OPTIONS)
    parser.add_argument("--kind", default=None, choices=OUTLIER_KINDS, help="outliers (default random)")
    parser.add_argument("--isam", action="store_true", help="also city10000 with iSAM2 beside batch")
    parser.add_argument(
        "--isam-kernels", nargs="+", default=None, choices=INCREMENTAL_OPTIONS, help="iSAM2 with each option"
    )
    parser.add_argument("--cell-timeout", type=float, default=None, help="seconds per cell (default 900)")
    parser.add_argument("--report", action="store_true", help="only rewrite the page and plots")
    parser.add_argument(
        "--worst", default=None, choices=ROBUST_OPTIONS, help="print an option's mean, worst table"
    )
    parser.add_argument("--spec", type=Path, default=SPEC, help="the grid the flags choose from")
    add_run_arguments(parser)
    args = parser.parse_args(argv)
    from loopgraph.eval.benchmarking.robust_report import report, worst_case_table

    page = args.out / "robust"
    if args.worst:
        print(worst_case_table(page / "cells", args.worst), end="")
        return 0
    if args.report:
        (page / "cells").mkdir(parents=True, exist_ok=True)
        report(page, plot=True)
        return 0
    if args.data_root is not None:
        os.environ["LOOPGRAPH_DATA"] = str(args.data_root.resolve())
    try:
        base = read_toml(args.spec)
        choices = dict(graphs=args.graphs, levels=args.levels, seeds=args.seeds, kind=args.kind,
                       time_limit=args.cell_timeout)  # fmt: skip
        if args.isam_kernels:
            tables = robust_tables(base, options=args.isam_kernels, incremental=True, **choices)
        else:
            tables = robust_tables(base, options=args.options, **choices)
        header = f"written by scripts/bench_robust.py {' '.join(argv if argv is not None else sys.argv[1:])}"
        run_spec(write_spec(tables, args.out / "bench_robust.toml", header), args.out, args)
        if args.isam:
            spec = write_spec(
                isam_tables(base, args.cell_timeout), args.out / "bench_robust_isam.toml", header
            )
            run_spec(spec, args.out, args)
    except (DataError, ValueError) as exc:
        print(f"bench_robust: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {page / 'bench_robust.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
