"""Payá et al. (seed 003) on the synthetic world: mu and step time against the number of components
and of particles, MCL against GTSAM on the same hypotheses, and the descriptors' heading error.

Per seed (``--seeds``, default 0 1 2; the world's 692 frames rendered once), per descriptor
(``fs``, ``gist``, ``hog``) and number of components (``--components``), one pass of the
topological-map method (``appearance-map``, ``frontend/methods/appearance_map.py``) gives the
loop hypotheses and the map's nodes; on the same pose graph (odometry + those hypotheses) run

- odometry alone, GTSAM (``BackendConfig()``, the default robust option) and MCL
  (``solver = "mcl"``, 200 particles as the paper's Fig. 2, and ``--particles`` at the default
  components as its Fig. 3);

and the Procrustes shape difference mu (``eval/procrustes.py``, no reflection) of the nodes'
positions (each node's representative frame, eq. 2) against the ground truth, the ATE of every
frame after a rigid SE(2) fit, and time per step: the method's ``observe`` (descriptor, eq. 1
distances, insertion) plus the MCL's prediction and update of that frame, one BLAS thread.
GTSAM's time per step is its batch solve over the frames (it is not run per frame).

Heading error: (a) the same place rendered at two headings (``--heading-views`` random poses of
the route, random turn, noise-free), the descriptor's relative heading against the turn; (b) on
the accepted loops that are true loops, the hypothesis' heading against the ground truth's.

Every cell is cached as one JSON line in ``--out``/cells.jsonl (resumable); ``--doc`` rewrites
the tables from the cache. Usage::

    python scripts/bench_paya.py --out /tmp/bench_paya [--seeds 0] [--doc docs/benchmarks/paya.md]
    python scripts/bench_paya.py --out /tmp/bench_paya --seeds --doc docs/benchmarks/paya.md  # tables only
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from loopgraph.backend.config import BackendConfig  # noqa: E402
from loopgraph.backend.pipeline import run_frontend  # noqa: E402
from loopgraph.backend.pose_graph import build_pose_graph  # noqa: E402
from loopgraph.backend.solve import solve  # noqa: E402
from loopgraph.eval.metrics import ate  # noqa: E402
from loopgraph.eval.procrustes import shape_difference  # noqa: E402
from loopgraph.eval.trajectory_io import trajectory_from_se2  # noqa: E402
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate, render_panorama, route_poses  # noqa: E402
from loopgraph.frontend.descriptors.global_appearance import make_descriptor  # noqa: E402
from loopgraph.frontend.geometry import se2_params, wrap_angle  # noqa: E402
from loopgraph.frontend.methods.appearance_map import AppearanceMapConfig, AppearanceMapMethod  # noqa: E402
from loopgraph.frontend.types import Sequence  # noqa: E402

COMPONENTS = {"fs": (8, 16, 32, 64), "gist": (1, 2, 4, 8), "hog": (2, 4, 8, 16)}
PAPER = {"fs": 32, "gist": 4, "hog": 8}  # fs: the paper's worked example; gist, hog: our defaults
PARTICLES = (50, 100, 200, 500, 1000, 2000)
VARIANTS = (("revisit", "particle"), ("paper", "particle"), ("revisit", "mean"))
"""(method ``loops`` rule, MCL ``mcl_landmark``): the defaults first, then the paper read literally."""
D_MAX = (0.08, 0.10, 0.12, 0.15, 0.20)  # Th_min = 1 / D_max tried for the defaults
NOTES_MARKER = "<!-- notes: kept when the tables are rewritten -->"


def _cache(out: Path) -> dict[str, dict]:
    path = out / "cells.jsonl"
    if not path.exists():
        return {}
    return {row["key"]: row for row in map(json.loads, path.read_text().splitlines()) if row}


def _append(out: Path, row: dict) -> None:
    with open(out / "cells.jsonl", "a") as handle:  # one line per cell: a cut run loses one cell at most
        handle.write(json.dumps(row) + "\n")


def _in_memory(sequence: Sequence) -> Sequence:
    """The sequence with its frames rendered once (every descriptor pass reuses them)."""
    frames = [sequence.frames[k] for k in range(len(sequence))]
    return Sequence(sequence.name, frames, sequence.sensors, sequence.loop_truth, sequence.provenance)


def _mu(truth: np.ndarray, poses: np.ndarray, nodes: np.ndarray) -> float:
    return shape_difference(
        se2_params(truth[nodes])[:, :2], se2_params(poses[nodes])[:, :2], allow_reflection=False
    )


def _ate(stamps, truth, poses) -> float:
    return ate(trajectory_from_se2(stamps, poses), trajectory_from_se2(stamps, truth), align="se2").rmse


def _front(sequence, descriptor, components, loops):
    config = AppearanceMapConfig(descriptor=descriptor, components=components, loops=loops)
    method = AppearanceMapMethod(config)
    front = run_frontend(sequence, method)
    return front, np.asarray(method.appearance_map().representatives)


def _cells(sequence, seed, descriptor, components, particles_list, cache, out, variant=VARIANTS[0]):
    loops, landmark = variant
    suffix = "" if variant == VARIANTS[0] else f"/{loops}/{landmark}"
    keys = [f"{seed}/{descriptor}/{components}/{p}{suffix}" for p in particles_list]
    if all(k in cache for k in keys):
        return
    front, nodes = _front(sequence, descriptor, components, loops)
    odometry = np.stack([f.odometry for f in sequence.frames])
    truth = np.stack([f.ground_truth for f in sequence.frames])
    config = BackendConfig()
    graph = build_pose_graph(odometry, np.asarray(config.odometry_sigmas), front.hypotheses, front.stamps)
    loop_truth = sequence.loop_truth
    correct = sum(bool(loop_truth[h.query, h.match]) for h in front.hypotheses)
    heading = [abs(float(wrap_angle(h.evidence["dtheta"] - (se2_params(truth[h.query])[2]
                                                           - se2_params(truth[h.match])[2]))))
               for h in front.hypotheses if loop_truth[h.query, h.match]]  # fmt: skip
    gtsam = solve(graph, config)
    n = len(graph)
    base = {
        "seed": seed, "descriptor": descriptor, "components": components, "frames": n,
        "loops": loops, "landmark": landmark,
        "nodes": len(nodes), "hypotheses": len(front.hypotheses), "correct": int(correct),
        "observe_ms": 1000 * float(front.frame_seconds.mean()),
        "mu_odometry": _mu(truth, odometry, nodes), "ate_odometry": _ate(front.stamps, truth, odometry),
        "mu_gtsam": _mu(truth, gtsam.poses, nodes), "ate_gtsam": _ate(front.stamps, truth, gtsam.poses),
        "gtsam_ms_per_step": 1000 * gtsam.seconds / n, "gtsam_accepted": int(gtsam.loop_accepted.sum()),
        "heading_error_deg_median": float(np.degrees(np.median(heading))) if heading else None,
        "heading_error_deg_p90": float(np.degrees(np.percentile(heading, 90))) if heading else None,
    }  # fmt: skip
    for particles, key in zip(particles_list, keys, strict=True):
        if key in cache:
            continue
        tick = time.perf_counter()
        mcl_config = BackendConfig(solver="mcl", particles=particles, mcl_seed=seed, mcl_landmark=landmark)
        mcl = solve(graph, mcl_config)
        mcl_ms = 1000 * (time.perf_counter() - tick) / n
        row = {**base, "key": key, "particles": particles, "mu_mcl": _mu(truth, mcl.poses, nodes),
               "ate_mcl": _ate(front.stamps, truth, mcl.poses), "mcl_ms_per_step": mcl_ms,
               "mcl_accepted": int(mcl.loop_accepted.sum()),
               "step_ms": base["observe_ms"] + mcl_ms}  # fmt: skip
        _append(out, row)
        cache[key] = row
        print(f"{key}: mu odo {row['mu_odometry']:.4f} mcl {row['mu_mcl']:.4f} gtsam {row['mu_gtsam']:.4f} "
              f"step {row['step_ms']:.2f} ms", flush=True)  # fmt: skip


def _heading_views(seed: int, views: int, cache: dict, out: Path) -> None:
    """Same place, two headings (noise-free renders): each descriptor's heading error."""
    key = f"heading/{seed}/{views}"
    if key in cache:
        return
    config = SyntheticConfig(seed=seed)
    rng = np.random.default_rng(seed)
    poses = route_poses(config)[rng.choice(config.frames, views, replace=False)]
    turns = rng.uniform(-np.pi, np.pi, views)
    errors: dict[str, list[float]] = {"fs": [], "gist": [], "hog": []}
    for pose, turn in zip(poses, turns, strict=True):
        a = render_panorama(config, pose)
        b = render_panorama(config, (pose[0], pose[1], pose[2] + turn))
        for name in errors:
            d = make_descriptor(name, PAPER[name])
            dtheta, _ = d.relative_heading(d.describe(b), d.describe(a))
            errors[name].append(abs(float(wrap_angle(dtheta - turn))))
    row = {"key": key, "seed": seed, "views": views}
    for name, e in errors.items():
        row[f"{name}_median_deg"] = float(np.degrees(np.median(e)))
        row[f"{name}_max_deg"] = float(np.degrees(np.max(e)))
    _append(out, row)
    cache[key] = row


def _thresholds(sequence, seed: int, cache: dict, out: Path) -> None:
    """Accepted loops and their precision against ``Th_min = 1 / D_max`` (how the defaults were chosen)."""
    for name in COMPONENTS:
        for d_max in D_MAX:
            key = f"threshold/{seed}/{name}/{d_max}"
            if key in cache:
                continue
            config = AppearanceMapConfig(descriptor=name, min_similarity=1.0 / d_max)
            method = AppearanceMapMethod(config)
            front = run_frontend(sequence, method)
            correct = sum(bool(sequence.loop_truth[h.query, h.match]) for h in front.hypotheses)
            row = {"key": key, "seed": seed, "descriptor": name, "d_max": d_max,
                   "nodes": len(method.appearance_map().members), "hypotheses": len(front.hypotheses),
                   "correct": int(correct)}  # fmt: skip
            _append(out, row)
            cache[key] = row
            print(
                f"{key}: {row['hypotheses']} loops, {row['correct']} true, {row['nodes']} nodes", flush=True
            )


def _timing(sequence, seed: int, repeats: int, cache: dict, out: Path) -> None:
    """Step time at the default components and 200 particles, ``repeats`` passes: the least-loaded one counts.

    The machine is shared; the fastest of several identical passes is the best estimate of the cost
    itself (contention only adds time).
    """
    for name in COMPONENTS:
        key = f"timing/{seed}/{name}/{repeats}"
        if key in cache:
            continue
        passes = []
        for _ in range(repeats):
            front, _ = _front(sequence, name, PAPER[name], "revisit")
            odometry = np.stack([f.odometry for f in sequence.frames])
            graph = build_pose_graph(odometry, np.asarray(BackendConfig().odometry_sigmas), front.hypotheses)
            tick = time.perf_counter()
            solve(graph, BackendConfig(solver="mcl", particles=200, mcl_seed=seed))
            mcl_ms = 1000 * (time.perf_counter() - tick) / len(graph)
            passes.append((1000 * float(front.frame_seconds.mean()), mcl_ms))
        observe, mcl = min(passes, key=sum)
        row = {"key": key, "seed": seed, "descriptor": name, "components": PAPER[name], "repeats": repeats,
               "observe_ms": observe, "mcl_ms": mcl, "step_ms": observe + mcl,
               "step_ms_all": [sum(p) for p in passes]}  # fmt: skip
        _append(out, row)
        cache[key] = row
        print(f"{key}: step {row['step_ms']:.2f} ms (passes {row['step_ms_all']})", flush=True)


def _mean(rows, field):
    values = [r[field] for r in rows if r.get(field) is not None]
    return float(np.mean(values)) if values else float("nan")


def _select(cells, name, components, particles):
    return [
        r
        for r in cells
        if (r["descriptor"], r["components"], r["particles"]) == (name, components, particles)
    ]


def _row(rows, *columns) -> str:
    """One table row: each column a literal (str) or (field, format) averaged over ``rows``."""
    parts = [c if isinstance(c, str) else format(_mean(rows, c[0]), c[1]) for c in columns]
    return "| " + " | ".join(parts) + " |"


def _variant(row: dict) -> tuple[str, str]:
    return row.get("loops", "revisit"), row.get("landmark", "particle")


def _doc(cache: dict) -> str:
    every = [r for k, r in cache.items() if not k.startswith(("heading/", "timing/", "threshold/"))]
    cells = [r for r in every if _variant(r) == VARIANTS[0]]
    seeds = ", ".join(map(str, sorted({r["seed"] for r in cells})))
    lines = [
        "# Payá et al. (seed 003): descriptors, topological map, MCL against GTSAM",
        "",
        f"Measured with `python scripts/bench_paya.py --out DIR` ({platform.machine()}, Python "
        f"{platform.python_version()}, one BLAS thread, two shared cores with other jobs: times are noisy; "
        f"ratios are measured side by side in one run). Synthetic world, 692 frames, seeds {seeds}; each "
        "figure is the mean over the seeds measured (their count is the `seeds` column).",
        "",
        "mu: Procrustes shape difference (no reflection) of the topological nodes' positions (their "
        "representative frames, eq. 2) against the ground truth. Step: the method's `observe` (descriptor, "
        "eq. 1 distances, four-step insertion) plus the MCL's prediction and update, per frame. GTSAM is a "
        "batch solve over the whole run, shown per frame for comparison.",
        "",
        "## mu and step time against the number of components (200 particles, Fig. 2)",
        "",
        "| descriptor | components | seeds | nodes | hypotheses | true | mu odometry | mu MCL | mu GTSAM "
        "| odometry / MCL | step ms | observe ms | MCL ms |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, comps in COMPONENTS.items():
        for c in comps:
            rows = _select(cells, name, c, 200)
            if rows:
                ratio = f"{_mean(rows, 'mu_odometry') / _mean(rows, 'mu_mcl'):.0f}x"
                lines.append(_row(rows, name, str(c), str(len(rows)), ("nodes", ".0f"), ("hypotheses", ".0f"),
                                  ("correct", ".0f"), ("mu_odometry", ".4f"), ("mu_mcl", ".5f"),
                                  ("mu_gtsam", ".5f"), ratio, ("step_ms", ".2f"), ("observe_ms", ".2f"),
                                  ("mcl_ms_per_step", ".2f")))  # fmt: skip
    lines += [
        "",
        "## mu and step time against the number of particles (Fig. 3)",
        "",
        "| descriptor | components | particles | seeds | mu MCL | ATE MCL [m] | MCL ms per step | step ms |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in COMPONENTS:
        for p in PARTICLES:
            rows = _select(cells, name, PAPER[name], p)
            if rows:
                lines.append(_row(rows, name, str(PAPER[name]), str(p), str(len(rows)), ("mu_mcl", ".5f"),
                                  ("ate_mcl", ".3f"), ("mcl_ms_per_step", ".2f"),
                                  ("step_ms", ".2f")))  # fmt: skip
    lines += [
        "",
        "## MCL against GTSAM on identical hypotheses (default components, 200 particles)",
        "",
        "| descriptor | seeds | loops in | accepted MCL | accepted GTSAM | mu odometry | mu MCL | mu GTSAM "
        "| ATE odometry [m] | ATE MCL | ATE GTSAM | ms per step MCL | GTSAM |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in COMPONENTS:
        rows = _select(cells, name, PAPER[name], 200)
        if rows:
            lines.append(_row(rows, name, str(len(rows)), ("hypotheses", ".0f"), ("mcl_accepted", ".0f"),
                              ("gtsam_accepted", ".0f"), ("mu_odometry", ".4f"), ("mu_mcl", ".5f"),
                              ("mu_gtsam", ".5f"), ("ate_odometry", ".3f"), ("ate_mcl", ".3f"),
                              ("ate_gtsam", ".3f"), ("mcl_ms_per_step", ".2f"),
                              ("gtsam_ms_per_step", ".2f")))  # fmt: skip
    timing = [r for k, r in cache.items() if k.startswith("timing/")]
    if timing:
        lines += [
            "",
            "## Step time, fastest of repeated passes (default components, 200 particles)",
            "",
            "The same pass run several times side by side; the fastest counts (on a shared machine "
            "contention only adds time). Paper: under 0.25 s a step; target with FS: at least 50x faster "
            "(<= 5 ms).",
            "",
            "| descriptor | components | seed | passes | step ms | observe ms | MCL ms | every pass [ms] "
            "| 0.25 s / step |",
            "|---|---:|---:|---:|---:|---:|---:|---|---:|",
        ]
        for r in sorted(timing, key=lambda r: (list(COMPONENTS).index(r["descriptor"]), r["seed"])):
            passes = ", ".join(f"{v:.2f}" for v in r["step_ms_all"])
            head = f"| {r['descriptor']} | {r['components']} | {r['seed']} | {r['repeats']} "
            lines.append(
                head + f"| {r['step_ms']:.2f} | {r['observe_ms']:.2f} | {r['mcl_ms']:.2f} | {passes} "
                f"| {250 / r['step_ms']:.0f}x |"
            )
    lines += [
        "",
        "## The paper read literally (default components, 200 particles)",
        "",
        "`loops = paper`: only step-3 joins are loops (one frame per revisit); `mcl_landmark = mean`: one "
        "landmark position for every particle (eq. 3 as printed). Default: `revisit` and `particle`.",
        "",
        "| descriptor | loops | landmark | seeds | loops in | accepted MCL | mu odometry | mu MCL | mu GTSAM "
        "| ATE MCL [m] | ATE GTSAM [m] |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in COMPONENTS:
        for loops, landmark in VARIANTS:
            rows = [r for r in _select(every, name, PAPER[name], 200) if _variant(r) == (loops, landmark)]
            if rows:
                lines.append(_row(rows, name, loops, landmark, str(len(rows)), ("hypotheses", ".0f"),
                                  ("mcl_accepted", ".0f"), ("mu_odometry", ".4f"), ("mu_mcl", ".5f"),
                                  ("mu_gtsam", ".5f"), ("ate_mcl", ".3f"), ("ate_gtsam", ".3f")))  # fmt: skip
    thresholds = [r for k, r in cache.items() if k.startswith("threshold/")]
    if thresholds:
        lines += [
            "",
            "## Th_min (how the defaults were chosen; default components)",
            "",
            "Th_min = 1 / D_max; accepted loops, how many are true (the world's 1.5 m loop truth) and their "
            "precision. The default per descriptor is the most precise (`DEFAULT_MIN_SIMILARITY`).",
            "",
            "| descriptor | seed | D_max | nodes | loops | true | precision |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        for r in thresholds:
            precision = r["correct"] / r["hypotheses"] if r["hypotheses"] else float("nan")
            lines.append(
                f"| {r['descriptor']} | {r['seed']} | {r['d_max']:.2f} | {r['nodes']} | {r['hypotheses']} "
                f"| {r['correct']} | {precision:.2f} |"
            )
    lines += [
        "",
        "## Heading error",
        "",
        "Same place at two headings (noise-free renders at random route poses, random turn), and the "
        "accepted loops that are true loops (default components; there the truth is the ground-truth yaw "
        "difference of two views up to 1.5 m apart, so parallax adds to the descriptor's own error).",
        "",
        "| descriptor | components | views | median [deg] | max [deg] | true loops: median [deg] "
        "| p90 [deg] |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    views = [r for k, r in cache.items() if k.startswith("heading/")]
    for name in COMPONENTS:
        if views:
            rows = _select(cells, name, PAPER[name], 200)
            worst = f"{max(v[name + '_max_deg'] for v in views):.2f}"
            turned = _row(views, name, str(PAPER[name]), str(sum(v["views"] for v in views)),
                          (name + "_median_deg", ".2f"), worst)  # fmt: skip
            lines.append(turned[:-1] + _row(rows, ("heading_error_deg_median", ".2f"),
                                            ("heading_error_deg_p90", ".2f")))  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2], help="none: only --doc")
    parser.add_argument("--heading-views", type=int, default=40)
    parser.add_argument(
        "--timing-repeats", type=int, default=3, help="passes of the step-time table (first seed)"
    )
    parser.add_argument("--doc", type=Path, default=None, help="write the tables here (from the cache)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    cache = _cache(args.out)
    for seed in args.seeds:
        _heading_views(seed, args.heading_views, cache, args.out)
        sequence = _in_memory(generate(SyntheticConfig(seed=seed)))
        for name, comps in COMPONENTS.items():  # Fig. 2 first (every descriptor), then Fig. 3
            for c in comps:
                _cells(sequence, seed, name, c, (200,) if c != PAPER[name] else PARTICLES, cache, args.out)
        if seed == args.seeds[0]:
            _timing(sequence, seed, args.timing_repeats, cache, args.out)
            _thresholds(sequence, seed, cache, args.out)
        for name in COMPONENTS:  # the paper read literally
            for variant in VARIANTS[1:]:
                _cells(sequence, seed, name, PAPER[name], (200,), cache, args.out, variant)
    if args.doc is not None:
        # the hand-written findings below NOTES_MARKER survive a rewrite of the tables
        old = args.doc.read_text() if args.doc.exists() else ""
        notes = old[old.index(NOTES_MARKER) :] if NOTES_MARKER in old else NOTES_MARKER + "\n"
        atomic_write_text(args.doc, _doc(cache) + "\n" + notes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
