"""The uniqueness test of ``laser-bayes`` (``frontend.laser.ambiguity``) on the loops of a dump (issue 20).

Reads a dump of ``scripts/laser_bayes_loops.py dump`` (the accepted loops with their exact poses
and information), takes the loops the appearance check verified (not ``tracked``), runs the
test on each (the query scan onto its match scan alone, from the stored alignment, the
method's default ICP screens) for a few offset sets and ratios, and counts how many of the
wrong-pose loops (``eval.loop_metrics.wrong_pose``: > 0.5 m or 0.1 rad off the reference) and
of the right ones it flags. A measurement of the test, not of the method: in a run, a flagged
match is not accepted and what follows changes.

Usage::

    PYTHONPATH=. python scripts/laser_bayes_loops.py dump freiburg-079 --overrides '{...}' --out D/fb.json
    PYTHONPATH=. python scripts/laser_ambiguity_loops.py D/fb.json
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from laser_bayes_loops import from_exact, laser_sequence  # noqa: E402

from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose  # noqa: E402
from loopgraph.frontend.laser.ambiguity import ambiguous_alignments  # noqa: E402
from loopgraph.frontend.laser.config import LaserBayesConfig  # noqa: E402
from loopgraph.frontend.scan_geometry import icp_target, scan_points  # noqa: E402
from loopgraph.frontend.scan_matching import IcpResult  # noqa: E402

SETTINGS = (((1.0, 2.0, 3.0, 4.0), 0.9), ((1.0, 2.0, 3.0, 4.0), 0.8), ((1.0, 2.0, 3.0), 0.9))


def flags(dump: dict) -> list[str]:
    """Report lines: per setting, the wrong-pose and right appearance loops the test flags."""
    sequence = laser_sequence(dump["log"], dump["seed"])
    frames = {f.index: f for f in sequence.frames}
    reference = np.asarray([f.ground_truth for f in sequence.frames])
    loops = [loop for loop in dump["loops"] if "tracked" not in loop["evidence"]]
    if not loops:
        return [f"{dump['log']} seed {dump['seed']}: no appearance-verified loop"]
    pairs = np.array([(loop["query"], loop["match"]) for loop in loops])
    poses = np.array([[[from_exact(x) for x in row] for row in loop["T_match_query"]] for loop in loops])
    info = np.array([[[from_exact(x) for x in row] for row in loop["information"]] for loop in loops])
    wrong = wrong_pose(loop_pose_errors(pairs, poses, reference))
    c = LaserBayesConfig()
    name = f"{dump['log']} seed {dump['seed']}"
    lines = [f"{name}: {len(loops)} appearance-verified loops, {int(wrong.sum())} wrong pose"]
    for offsets, ratio in SETTINGS:
        flagged = []
        for loop, T, information in zip(loops, poses, info, strict=True):
            query = scan_points(frames[loop["query"]].scan)
            evidence = {k: from_exact(v) for k, v in loop["evidence"].items()}
            res = IcpResult(T, information, evidence["icp_inlier_fraction"], evidence["icp_rmse"], True, 0)
            target = icp_target(scan_points(frames[loop["match"]].scan))
            flagged += ambiguous_alignments(
                query,
                [(target, res)],
                offsets,
                c.icp_ambiguity_distance,
                ratio,
                c.icp_max_rmse,
                inlier_distance=c.icp_inlier_distance,
                screen=c.icp_screen,
                coarse_stride=max(1, len(query) // c.icp_coarse_points),
            )
        f = np.asarray(flagged)
        lines.append(
            f"  offsets {list(offsets)} m, ratio {ratio}: ambiguous {int((f & wrong).sum())} of "
            f"{int(wrong.sum())} wrong-pose, {int((f & ~wrong).sum())} of {int((~wrong).sum())} right"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    """Print the counts of each dump given."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dumps", type=Path, nargs="+")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    for path in args.dumps:
        try:
            dump = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            parser.error(f"{path}: not a dump of scripts/laser_bayes_loops.py ({error})")
        print("\n".join(flags(dump)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
