"""Loop-detection benchmark: methods x datasets through ``loopgraph.detect``, and the iBoW-LCD row.

A thin command line over the sweep (``loopgraph.eval.sweep``): ``--methods`` and ``--datasets``
choose values of the axes of ``scripts/sweeps/loops.toml``; the spec so made is written to
``OUT/bench_loops.toml`` (``loopgraph sweep OUT/bench_loops.toml --out OUT`` runs the same
cells) and run on a local Dask cluster (``--workers``), an existing one (``--scheduler``) or in
this process (``--serial``). Every cell is one ``detect`` cell, kept in ``OUT/cells``
(resumable), scored by the one convention of ``eval/loop_metrics.py`` (every query with a true
loop counts, no answer = score 0):

- Lip6 Outdoor with the Angeli and the Tsintotas ground truth: ±10 frames, matches more than 40
  frames back (the protocol iBoW-LCD's reference figure uses);
- the synthetic world at seeds 0, 1, 2 (its own radius truth, ±0 frames, matches more than 40
  frames back).

Figures per cell: recall at 100 % precision, PR-AUC, average precision, and milliseconds per
frame on one BLAS thread, features included (mean, and mean over the last 10 % of the frames so
that growth with the map shows). A method that needs data a dataset lacks (``laser-bayes`` on
images only) gets "n/a"; a method run outside its assumptions (``fs`` on Lip6's pinhole frames
assumes 360° panoramas) is marked. iBoW-LCD's published per-frame output is scored by the same
function (its time is its own reported processing time, on its authors' machine).

Writes ``--doc`` (default ``docs/benchmarks/loops.md``) through ``eval.sweep.benchmark_reports``,
besides the sweep's ``OUT/results.csv`` and ``OUT/report.md``. Cells cached by the script before
it ran on the sweep (``OUT/cells/<method>__<dataset>.json``) are not read: they are run again.
Usage::

    python scripts/bench_loops.py --out /tmp/bench_loops [--methods fs laser-bayes] [--doc FILE]
"""

from __future__ import annotations

import os

# One BLAS thread, as the figures say (must precede the numpy import; the workers get it too).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from loopgraph.eval.config_io import read_toml  # noqa: E402
from loopgraph.eval.sweep.spec import with_changes, write_spec  # noqa: E402
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.errors import DataError  # noqa: E402

__all__ = ["SPEC", "main", "loop_tables"]

SPEC = Path(__file__).resolve().parent / "sweeps" / "loops.toml"
"""The benchmark's grid; the flags' defaults are its values."""


def _name(entry: str | dict) -> str:
    return entry if isinstance(entry, str) else entry.get("name", entry["source"])


def loop_tables(base: dict, *, methods: list[str] | None = None, datasets: list[str] | None = None) -> dict:
    """``base`` (``loops.toml``'s tables) with the chosen methods and datasets (by name; None: all).

    Raises
    ------
    ValueError
        A dataset name ``base`` does not have.
    """
    entries = base["sweep"]["datasets"]
    if datasets is not None:
        known = {_name(e): e for e in entries}
        unknown = [d for d in datasets if d not in known]
        if unknown:
            raise ValueError(f"unknown dataset(s) {', '.join(unknown)}; choose from {', '.join(known)}")
        entries = [known[d] for d in datasets]
    return with_changes(base, {("sweep", "methods"): methods, ("sweep", "datasets"): entries})


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) the benchmark and write its page; see the module docstring."""
    from loopgraph.eval.commands.sweep import add_run_arguments, run_spec
    from loopgraph.eval.sweep.benchmark_reports import loops_page
    from loopgraph.frontend.methods import method_class

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, required=True, help="sweep folder (cells done there are not rerun)"
    )
    parser.add_argument(
        "--methods", nargs="+", default=None, help="registered method names (default: the spec's)"
    )
    parser.add_argument(
        "--datasets", nargs="+", default=None, help="dataset names of the spec (default: all)"
    )
    parser.add_argument("--data", type=Path, default=None, help="data root (default $LOOPGRAPH_DATA)")
    parser.add_argument("--doc", type=Path, default=Path("docs/benchmarks/loops.md"), help="markdown page")
    parser.add_argument("--spec", type=Path, default=SPEC, help="the grid the flags choose from")
    add_run_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.data is not None:
        os.environ["LOOPGRAPH_DATA"] = str(args.data.resolve())
    try:
        for method in args.methods or ():
            method_class(method)  # unknown names fail before any work
        tables = loop_tables(read_toml(args.spec), methods=args.methods, datasets=args.datasets)
        header = f"written by scripts/bench_loops.py {' '.join(argv if argv is not None else sys.argv[1:])}"
        result = run_spec(write_spec(tables, args.out / "bench_loops.toml", header), args.out, args)
    except (DataError, ValueError) as exc:
        print(f"bench_loops: error: {exc}", file=sys.stderr)
        return 2
    command = "python scripts/bench_loops.py --out DIR --methods " + " ".join(tables["sweep"]["methods"])
    args.doc.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.doc, loops_page(result.records, command))
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
