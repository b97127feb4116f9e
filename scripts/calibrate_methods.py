"""Fit the shipped score-to-belief calibration of fusable methods (``frontend/evidence/calibration.toml``).

Training split: the synthetic world at seeds 10, 11, 12 (692 frames each), never a sequence a
benchmark scores (those use seeds 0-2 and Lip6 Outdoor). Per method, each query's hypothesis
(the one the method accepted, else its best candidate: ``frontend.evidence.fusion.source_hypotheses``)
is labelled correct when the world's loop truth holds it (0 frames of tolerance); the accepted and
the other hypotheses get isotonic knots each, and the method its measured ignorance, once over
every hypothesis (variant ``images``) and once over those the odometry source does not
contradict (variant ``odometry``; see ``frontend.evidence.calibration``). Member runs are cached
(``scripts/fusion_cache.py``). Usage::

    .venv/bin/python scripts/calibrate_methods.py --cache results/fusion [--out FILE.toml]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from fusion_cache import DATASETS, TRAINING, member_cell  # noqa: E402

from loopgraph.eval.config_io import dumps_toml  # noqa: E402
from loopgraph.eval.loop_metrics import near_truth  # noqa: E402
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.evidence.calibration import CALIBRATION_FILE, VARIANTS, fit_calibration  # noqa: E402
from loopgraph.frontend.evidence.dempster_shafer import NOT_H  # noqa: E402
from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, odometry_evidence  # noqa: E402
from loopgraph.frontend.evidence.fusion import source_hypotheses  # noqa: E402

METHODS = ("sphere-tsidf", "fs", "laser-bayes", "ds-cluster")
COMMAND = ".venv/bin/python scripts/calibrate_methods.py --cache results/fusion"


def training_rows(method: str, cache: Path, datasets=TRAINING) -> dict[str, np.ndarray]:
    """``scores``, ``accepted``, ``correct`` and ``consistent`` (odometry does not contradict it)
    of the method's hypotheses over the training datasets, shape (K,) each."""
    rows: dict[str, list] = {"scores": [], "accepted": [], "correct": [], "consistent": []}
    config = DsFilterConfig()
    for dataset in datasets:
        cell = member_cell(method, dataset, cache)
        hyps, flags = source_hypotheses(cell["detections"])
        near = near_truth(cell["truth"], DATASETS[dataset][2])
        pairs = np.array([(h.query, h.match) for h in hyps], dtype=np.int64).reshape(-1, 2)
        positions = np.array([o[:2, 2] for o in cell["odometry"]])
        against = [m[{NOT_H}] for m in odometry_evidence(pairs, positions, config)]
        rows["scores"] += [h.score for h in hyps]
        rows["accepted"] += flags.tolist()
        rows["correct"] += [bool(near[q, m]) for q, m in pairs]
        rows["consistent"] += [a < 0.5 for a in against]
    return {k: np.array(v, dtype=np.float64 if k == "scores" else bool) for k, v in rows.items()}


def _table(cal) -> dict:
    return {
        "ignorance": round(cal.ignorance, 4), "auc": round(cal.auc, 4),
        **{
            part: {
                "samples": knots.samples, "positives": knots.positives,
                "scores": [round(v, 6) for v in knots.scores],
                "beliefs": [round(v, 4) for v in knots.beliefs],
            }
            for part, knots in (("accepted", cal.accepted), ("candidate", cal.candidate))
        },
    }  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=CALIBRATION_FILE)
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument(
        "--seeds-of", nargs="*", default=[], metavar="METHOD=N",
        help="train METHOD on the first N training seeds only (a slow method when compute is short)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    limits = {k: int(v) for k, v in (item.split("=") for item in args.seeds_of)}
    tables = {}
    for method in args.methods:
        rows = training_rows(method, args.cache, TRAINING[: limits.get(method, len(TRAINING))])
        tables[method] = {"training": list(TRAINING[: limits.get(method, len(TRAINING))])}
        for variant in VARIANTS:
            keep = rows["consistent"] if variant == "odometry" else np.ones(len(rows["scores"]), dtype=bool)
            cal = fit_calibration(rows["scores"][keep], rows["accepted"][keep], rows["correct"][keep])
            tables[method][variant] = _table(cal)
            print(f"{method} {variant}: {keep.sum()} hypotheses, {rows['correct'][keep].sum()} correct, "
                  f"{rows['accepted'][keep].sum()} accepted, AUC {cal.auc:.3f}, "
                  f"ignorance {cal.ignorance:.3f}",
                  flush=True)  # fmt: skip
    command = COMMAND + "".join(f" --seeds-of {item}" for item in args.seeds_of)
    header = (
        "Score-to-belief calibration of each method (frontend.evidence.calibration), fitted on the\n"
        "synthetic world's training seeds (each method's `training`). Regenerate with:\n"
        f"  {command}"
    )
    atomic_write_text(args.out, dumps_toml(tables, header=header))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
