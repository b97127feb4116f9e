"""Bit-identity check of method ``laser-bayes``: its loops and candidates, dumped exactly, compared.

``dump`` runs the method alone on a CARMEN log (``reference+noise`` odometry) or the synthetic
world and writes every accepted loop (query, match, score, evidence, ``T_match_query``,
information) and every frame's candidates (query, match, score) to JSON, floats as
``float.hex`` so that equal files mean bit-identical results, with the run's CPU ms per scan.
``compare`` says whether two dumps are identical and, when not, where they first differ. Run
``dump`` once with each code version (e.g. a ``git archive`` of the other commit put first on
``PYTHONPATH``, from a directory outside the worktree), then ``compare``.

Usage::

    PYTHONPATH=. python scripts/laser_bayes_loops.py dump aces --out DIR/aces_new.json
    PYTHONPATH=. python scripts/laser_bayes_loops.py compare DIR/aces_old.json DIR/aces_new.json
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets import load_sequence  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402


def _exact(value):
    """A JSON value holding ``value`` exactly: floats (and arrays of them) as ``float.hex``."""
    if value is None:
        return None
    if isinstance(value, dict):
        return {str(k): _exact(v) for k, v in sorted(value.items())}
    array = np.asarray(value)
    if array.ndim == 0:
        return float(array).hex() if array.dtype.kind == "f" else array.item()
    return [_exact(v) for v in array]


def from_exact(value):
    """The float a dump holds as ``float.hex`` (other values as they are)."""
    return float.fromhex(value) if isinstance(value, str) else value


def laser_sequence(log: str, seed: int):
    """The sequence a dump is of: ``synthetic`` at ``seed``, or a shared CARMEN log with its
    ``reference+noise`` odometry at ``seed``."""
    if log == "synthetic":
        return load_sequence("synthetic", {"seed": seed})[0]
    path = data_root() / "carmen" / f"{log}-corrected.log.gz"
    return load_sequence(path, {"odometry": "reference+noise", "seed": seed})[0]


def dump(log: str, seed: int, overrides: dict) -> dict:
    """Accepted loops and per-frame candidates of one method run, exactly, and its CPU ms per scan."""
    from loopgraph.frontend.methods import make_method

    sequence = laser_sequence(log, seed)
    method = make_method("laser-bayes", overrides)
    candidates = []
    cpu = time.process_time()
    for frame in sequence.frames:
        detection = method.observe(frame)
        candidates.append([[h.query, h.match, _exact(h.score)] for h in detection.candidates])
    cpu = time.process_time() - cpu
    loops = [
        {
            "query": h.query,
            "match": h.match,
            "score": _exact(h.score),
            "evidence": _exact(dict(h.evidence)),
            "T_match_query": _exact(h.T_match_query),
            "information": _exact(h.information),
        }
        for h in method.finish()
    ]
    return {
        "log": log,
        "seed": seed,
        "overrides": overrides,
        "cpu_ms_per_scan": 1000 * cpu / len(sequence.frames),
        "loops": loops,
        "candidates": candidates,
    }


def compare(first: dict, second: dict) -> str:
    """One line: identical, or the first loop / frame where the two dumps differ."""
    name = f"{first['log']} seed {first['seed']}"
    if first["loops"] != second["loops"]:
        if len(first["loops"]) != len(second["loops"]):
            return f"{name}: DIFFERENT, {len(first['loops'])} against {len(second['loops'])} loops"
        k = next(k for k, (a, b) in enumerate(zip(first["loops"], second["loops"], strict=True)) if a != b)
        return f"{name}: DIFFERENT from loop {k} ({first['loops'][k]['query']}, {first['loops'][k]['match']})"
    if first["candidates"] != second["candidates"]:
        pairs = zip(first["candidates"], second["candidates"], strict=False)
        k = next((k for k, (a, b) in enumerate(pairs) if a != b), None)
        return f"{name}: same loops, candidates DIFFERENT (first at frame {k}, or in the frame count)"
    return (
        f"{name}: identical ({len(first['loops'])} loops with poses, information and evidence, "
        f"{len(first['candidates'])} frames' candidates; CPU {first['cpu_ms_per_scan']:.1f} and "
        f"{second['cpu_ms_per_scan']:.1f} ms a scan)"
    )


def main(argv: list[str] | None = None) -> int:
    """``dump`` writes one run's JSON; ``compare`` prints whether two are identical (exit 1 if not)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("dump", help="run the method and write its loops")
    run.add_argument("log", help="a CARMEN log name (e.g. aces) or 'synthetic'")
    run.add_argument("--out", type=Path, required=True)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--overrides", default="{}", help="JSON of LaserBayesConfig fields")
    check = commands.add_parser("compare", help="compare two dumps")
    check.add_argument("first", type=Path)
    check.add_argument("second", type=Path)
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    if args.command == "dump":
        result = dump(args.log, args.seed, json.loads(args.overrides))
        atomic_write_text(args.out, json.dumps(result))
        print(f"{args.log}: {len(result['loops'])} loops, CPU {result['cpu_ms_per_scan']:.1f} ms a scan")
        return 0
    dumps = []
    for path in (args.first, args.second):
        try:
            dumps.append(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError) as error:
            parser.error(f"{path}: not a dump of this script ({error})")
    line = compare(*dumps)
    print(line)
    return 0 if ": identical" in line else 1


if __name__ == "__main__":
    sys.exit(main())
