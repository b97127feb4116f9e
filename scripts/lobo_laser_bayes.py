"""Leave-one-building-out choice of the ``laser-bayes`` parameters changed for recall (issue 20).

Every configuration of a small grid runs through the whole pipeline (method -> pose graph ->
the default back end; ``experiment_laser_bayes.run_case``) on the four shared CARMEN logs
(``reference+noise``, seed 0) and on the synthetic world (seeds 0, 1, 2); ACES seeds 3 and 4
(``EXTRA``) are reported beside them, outside the rule. For each log held out, the configuration is
chosen on the other three logs and the synthetic world, and reported on the held-out log:

1. feasible: no accepted loop with a wrong pose (> 0.5 m or 0.1 rad off the reference) on the
   three tuning logs nor on the synthetic world, and the synthetic world never ends worse than
   its odometry (ATE ratio <= 1 at every seed). (Until the sixth session the synthetic world's
   wrong-pose loops did not count: an entry that kept one there, ending seed 0 at ratio 0.9997,
   was feasible, and the rule chose it by one more loop on Intel.)
2. among the feasible ones the largest mean loop recall (3 m truth) on the tuning logs, then the
   smallest mean ATE ratio; when none is feasible, the fewest wrong-pose loops first.

The default configuration is the one the same rule picks with all four logs as tuning set.
Rows are cached in ``--out/cache.json`` (atomic writes) and reused: the command resumes (use one
``--out`` per back-end setting: ``--robust``, ``--odometry-sigmas``).

Usage::

    PYTHONPATH=. python scripts/lobo_laser_bayes.py --out results/lobo_laser_bayes [--configs NAME ...]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from experiment_laser_bayes import run_case  # noqa: E402

from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402

LOGS = ("aces", "csail", "intel", "freiburg-079")
SYNTHETIC_SEEDS = (0, 1, 2)
# other noise seeds, reported beside the grid but not used by the selection rule: ACES drifts most
# with seeds 3 and 4 (the seeds that failed the linear gate)
EXTRA = (("aces", 3), ("aces", 4))
# the parameters changed for recall and for the synthetic world's twin places; the first entry is
# the behaviour before issue 20 (with the faster verification)
_QUADRATIC = {"odometry_sigma_xy_quadratic": 3e-4, "odometry_bias_correction": False}
_LINEAR = {"odometry_sigma_xy_quadratic": 0.0, "odometry_bias_correction": False}
_BIAS = {"odometry_sigma_xy_quadratic": 0.0, "odometry_bias_correction": True}
# the tracking knobs of the third session, off in the entries before it (their defaults then)
_NO_BACK = {"track_back": False, "track_targets": 1, "track_first": False}
# the fourth session's knobs, off in the entries before it
_NO_SUBMAP = {"track_submap_scans": 0, "track_max_shift": 0.0, "track_span_from_anchor": False}
# the fifth session's inlier screens (speed), off in the entries before it
_NO_LATE = {"icp_fraction_screen": ()}
_LATE = {"icp_fraction_screen": ((12, 0.45), (16, 0.45), (20, 0.5))}
# the third session's uniqueness test of an alignment (frontend.laser.ambiguity)
_UNIQUE = {"icp_ambiguity_offsets": [1.0, 2.0, 3.0, 4.0]}
_TRACK = {"accept_partners": True, "track_window": 10, **_NO_BACK, **_NO_SUBMAP, **_NO_LATE}
_NO_TRACK = {"accept_partners": False, "track_window": 0, **_NO_BACK, **_NO_SUBMAP, **_NO_LATE}
# the third session's default
_FIRST = {**_TRACK, **_BIAS, "track_back": True, "track_targets": 3, "track_first": True}
# the fourth session's best recall entry (its LOBO row "track30, ..., shift 0.5, near")
_BEST = {
    **_FIRST,
    "track_window": 30,
    "track_submap_scans": 2,
    "track_max_shift": 0.5,
    "track_span_from_anchor": True,
}
GRID = {
    "today": {**_NO_TRACK, **_QUADRATIC},
    "track10": {**_TRACK, **_QUADRATIC},
    "linear gate": {**_NO_TRACK, **_LINEAR},
    "track10, linear gate": {**_TRACK, **_LINEAR},
    "bias gate": {**_NO_TRACK, **_BIAS},
    "track10, bias gate": {**_TRACK, **_BIAS},
    # issue 20, third session: the scans before a revisit's first accepted loop tracked back
    "track10, bias gate, back": {**_TRACK, **_BIAS, "track_back": True},
    "track10, bias gate, back, 3 targets": {**_TRACK, **_BIAS, "track_back": True, "track_targets": 3},
    "track10, bias gate, back, 3 targets, first": {
        **_TRACK,
        **_BIAS,
        "track_back": True,
        "track_targets": 3,
        "track_first": True,
    },
    # speed: two scans per tried node instead of three
    "track10, bias gate, back, 3 targets, first, 2 scans": {
        **_TRACK,
        **_BIAS,
        "track_back": True,
        "track_targets": 3,
        "track_first": True,
        "icp_candidates": 2,
    },
    # issue 20, fourth session: the tracking aligns onto a local submap, the mapped scans 2
    # either side of the target merged by the odometry; the tracking reaches 10 / 30 scans
    "track10, bias gate, back, 3 targets, first, submap 2": {**_FIRST, "track_submap_scans": 2},
    "track30, bias gate, back, 3 targets, first, submap 2": {
        **_FIRST,
        "track_window": 30,
        "track_submap_scans": 2,
    },
    # the tracked alignment within 0.3 m of its prediction; the targets near the anchor's match
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near": {
        **_FIRST,
        "track_window": 30,
        "track_submap_scans": 2,
        "track_max_shift": 0.5,
        "track_span_from_anchor": True,
    },
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.3, near": {
        **_FIRST,
        "track_window": 30,
        "track_submap_scans": 2,
        "track_max_shift": 0.3,
        "track_span_from_anchor": True,
    },
    # issue 20, fifth session: the uniqueness test of the appearance check's alignments
    # (frontend.laser.ambiguity), and the tracking's fitness bound lowered to 0.5 (measured in
    # the fourth session's diagnostic), on the best recall entry above
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique": {
        **_BEST,
        **_UNIQUE,
    },
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique 0.8": {
        **_BEST,
        **_UNIQUE,
        "icp_ambiguity_ratio": 0.8,
    },
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, inliers 0.5": {
        **_BEST,
        "track_min_inliers": 0.5,
    },
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique, inliers 0.5": {
        **_BEST,
        **_UNIQUE,
        "track_min_inliers": 0.5,
    },
    # Lowe's ratio test on the candidate places (frontend.laser.alignment._aliased), with the
    # uniqueness test
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique, places 0.8": {
        **_BEST,
        **_UNIQUE,
        "icp_place_ratio": 0.8,
    },
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique, places 0.8, "
    "inliers 0.5": {
        **_BEST,
        **_UNIQUE,
        "icp_place_ratio": 0.8,
        "track_min_inliers": 0.5,
    },
    # the uniqueness test on the default (the third session's entry)
    "track10, bias gate, back, 3 targets, first, unique": {
        **_FIRST,
        **_UNIQUE,
    },
    # the lead, fifth session: a bound on the sigma an alignment states (the wrong-pose
    # tolerance, 0.5 m), with the uniqueness test, on the best recall entry and with the late
    # screens of today's default
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique, sigma 0.5, late screen": {
        **_BEST,
        **_UNIQUE,
        "icp_max_sigma": 0.5,
        **_LATE,
    },
    "track20, bias gate, back, 3 targets": {
        **_TRACK,
        **_BIAS,
        "track_window": 20,
        "track_back": True,
        "track_targets": 3,
    },
    # issue 20, fifth session (speed): the default with the inlier screens alone at iterations
    # 12, 16 (the final gate) and 20, ramping from icp_screen's 0.3 / 0.4 towards the 0.6 an
    # accepted loop needs
    "track10, bias gate, back, 3 targets, first, late screen": {**_FIRST, **_LATE},
    # issue 20, sixth session: the entries above with the late screens of today's default, for the
    # back end whose settle keeps a supported loop only beside an agreeing neighbour kept too
    "track10, bias gate, back, 3 targets, first, unique, late screen": {
        **_FIRST,
        **_UNIQUE,
        **_LATE,
    },
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, late screen": {**_BEST, **_LATE},
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique, late screen": {
        **_BEST,
        **_UNIQUE,
        **_LATE,
    },
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique, inliers 0.5, "
    "late screen": {
        **_BEST,
        **_UNIQUE,
        "track_min_inliers": 0.5,
        **_LATE,
    },
    # issue 20, sixth session (speed): the entry above with inlier screens for the tracking's runs
    # too (they change tracked loops; measured with the fifth session's back end)
    "track30, bias gate, back, 3 targets, first, submap 2, shift 0.5, near, unique, late screen, "
    "track screen": {
        **_BEST,
        **_UNIQUE,
        **_LATE,
        "track_fraction_screen": ((16, 0.45), (20, 0.5)),
    },
}


def cases(
    names: list[str] | None = None, robust: str | None = None, odometry_sigmas: list[float] | None = None
) -> list[tuple[str, dict]]:
    """(grid name, case) for every run: the synthetic world and the small logs first, Freiburg last.

    ``names`` limits the runs to those grid entries, run in that order (all when None);
    ``robust`` is the back end's robust option and ``odometry_sigmas`` its odometry sigmas (its
    defaults when None).
    """
    backend = {} if robust is None else {"robust": robust}
    if odometry_sigmas is not None:
        backend["odometry_sigmas"] = tuple(odometry_sigmas)

    def case(log: str, seed: int, method: dict) -> dict:
        odometry = "synthetic" if log == "synthetic" else "reference+noise"
        return {
            "group": "lobo",
            "log": log,
            "odometry": odometry,
            "seed": seed,
            "method": method,
            "backend": backend,
        }

    grid = dict(GRID) if names is None else {n: GRID[n] for n in names}  # in the order asked
    out = []
    for name, method in grid.items():
        out += [(name, case("synthetic", s, method)) for s in SYNTHETIC_SEEDS]
        out += [(name, case(log, 0, method)) for log in LOGS[:-1]]
    out += [(name, case(log, seed, method)) for name, method in grid.items() for log, seed in EXTRA]
    return out + [(name, case(LOGS[-1], 0, method)) for name, method in grid.items()]


def key_of(case: dict) -> str:
    """The cache key of a case: the log name for seed 0 of a CARMEN log, else ``log/seed``."""
    return (
        case["log"] if case["log"] != "synthetic" and case["seed"] == 0 else f"{case['log']}/{case['seed']}"
    )


def choose(rows: dict, tuning: tuple[str, ...]) -> str:
    """The grid entry the selection rule of the module docstring picks on ``tuning`` logs."""

    def key(name: str):
        logs = [rows[name][log] for log in tuning]
        synthetic = [rows[name][f"synthetic/{s}"] for s in SYNTHETIC_SEEDS]
        wrong = sum(r["wrong_pose_loops"] for r in [*logs, *synthetic])
        feasible = wrong == 0 and all((r["ate_ratio"] or 0) <= 1.0 for r in synthetic)
        recall = np.mean([r["loop_recall"] or 0.0 for r in logs])
        ratio = np.mean([r["ate_ratio"] for r in logs])
        return (not feasible, wrong if not feasible else 0, -recall, ratio)

    return min(rows, key=key)


def _cell(r: dict) -> str:
    prec = "n/a" if r["loop_precision"] is None else f"{r['loop_precision']:.2f}"
    # the front end's proposals and their wrong poses, where measured
    front = (
        f" ({r['frontend_wrong_pose_loops']} of {r['loops_proposed']})"
        if "frontend_wrong_pose_loops" in r
        else ""
    )
    return (
        f"{r['ate_ratio']:.3f} / {r['loop_recall'] or 0:.3f} / {r['wrong_pose_loops']}{front} / {prec} / "
        f"{r['cpu_ms_per_scan']:.0f}"
    )


def report(rows: dict) -> str:
    """Markdown: every grid entry on every case, then the leave-one-building-out choices."""
    needed = [*LOGS, *(f"synthetic/{s}" for s in SYNTHETIC_SEEDS)]
    complete = {n: r for n, r in rows.items() if n in GRID and all(k in r for k in needed)}
    lines = [
        "Cells: ATE ratio / recall (3 m truth) / wrong-pose loops kept by the back end (where measured, "
        "in brackets: wrong-pose loops of those the front end proposed) / precision (3 m truth) / "
        "CPU ms per scan.",
        "",
        "| configuration | "
        + " | ".join(LOGS)
        + " | "
        + " | ".join(f"synthetic {s}" for s in SYNTHETIC_SEEDS)
        + " | "
        + " | ".join(f"{log} seed {seed}" for log, seed in EXTRA)
        + " |",
        "|---|" + "---|" * (len(LOGS) + len(SYNTHETIC_SEEDS) + len(EXTRA)),
    ]
    for name in GRID:
        if name not in rows:
            continue
        cells = [_cell(rows[name][k]) if k in rows[name] else "-" for k in LOGS]
        extra = [f"synthetic/{s}" for s in SYNTHETIC_SEEDS] + [f"{log}/{seed}" for log, seed in EXTRA]
        cells += [_cell(rows[name][k]) if k in rows[name] else "-" for k in extra]
        lines.append(f"| {name} (`{json.dumps(GRID[name])}`) | " + " | ".join(cells) + " |")
    if len(complete) >= 2:
        lines += [
            "",
            f"Leave-one-building-out among the complete entries: {', '.join(complete)}.",
            "",
            "| held out | chosen on the other three + synthetic | held-out ATE ratio | recall | wrong pose "
            "| precision (3 m) |",
            "|---|---|---:|---:|---:|---:|",
        ]
        for held in LOGS:
            name = choose(complete, tuple(log for log in LOGS if log != held))
            r = complete[name][held]
            prec = "n/a" if r["loop_precision"] is None else f"{r['loop_precision']:.3f}"
            lines.append(
                f"| {held} | {name} | {r['ate_ratio']:.3f} | {r['loop_recall'] or 0:.3f} | "
                f"{r['wrong_pose_loops']} | {prec} |"
            )
        lines += ["", f"Chosen with all four logs as tuning set (the default): **{choose(complete, LOGS)}**."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run (or reuse) every case and write ``report.md`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--configs", nargs="*", default=None, help="only these grid entries")
    parser.add_argument("--robust", default=None, help="the back end's robust option (default: its default)")
    parser.add_argument(
        "--odometry-sigmas",
        type=float,
        nargs=3,
        default=None,
        help="the back end's odometry sigmas [m, m, rad] (default: its default)",
    )
    args = parser.parse_args(argv)
    unknown = set(args.configs or ()) - set(GRID)
    if unknown:
        parser.error(f"unknown grid entries {sorted(unknown)}; choose from {sorted(GRID)}")
    args.out.mkdir(parents=True, exist_ok=True)
    cache = args.out / "cache.json"
    rows: dict = json.loads(cache.read_text()) if cache.exists() else {}
    for name, case in cases(args.configs, args.robust, args.odometry_sigmas):
        key = key_of(case)
        if key in rows.get(name, {}):
            continue
        rows.setdefault(name, {})[key] = run_case(case)
        atomic_write_text(cache, json.dumps(rows, indent=1))
        r = rows[name][key]
        print(name, key, _cell(r), flush=True)
        atomic_write_text(args.out / "report.md", report(rows))
    text = report(rows)
    atomic_write_text(args.out / "report.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
