"""Dempster-Shafer evidence on the synthetic world (and Lip6 Outdoor): the figures of docs/benchmarks/ds.md.

Experiments (default synthetic world, seed 0, 692 frames; BLAS on one thread):

1. ``ds-cluster`` hypotheses with their masses before and after evidence, each labelled correct
   (a ground-truth loop), twin (within 3 frames of a ``self_similar_pairs`` pair) or other; with
   the odometry source (default) and images only (``odometry_drift = 0``): the paper's Fig. 8 as
   a table (``ds_cluster_hypotheses.csv``).
2. The Fourier Signature shortlist (40, the default, and 10) against all pairs (``shortlist = 0``)
   on the first ``--short-frames`` frames: accepted hypotheses lost and the run time.
3. ``fs`` at its default ``min_score`` and lowered, each with ``[filter] name = "none"`` and
   ``"ds"`` through ``loopgraph.process``: wrong loops reaching the back end, correct ones kept,
   ATE; and ``ds_filter`` on ``fs``'s default hypotheses over a grid of its parameters.
4. ``loopgraph process synthetic --method ds-cluster``: ATE ratio and loop precision, with the
   odometry evidence (default) and images only.
5. With ``--lip6``: ``loopgraph.detect`` of ``ds-cluster`` on Lip6 Outdoor (R@100P, AUC, time).
6. With ``--seeds``: ``ds_filter`` on ``fs``'s default hypotheses of each seed, cycle tolerance
   0.5 / 0.75 m x group selection off / on x offset consensus off / 1 m (correct kept, wrong
   reaching the back end).
7. With ``--process-seeds``: ``loopgraph.process`` of ``laser-bayes`` (its default gate and the
   earlier, wider one) and of ``fs`` on those seeds, with the filter off, at its defaults and
   (laser-bayes) with ``belief = "icp_inlier_fraction"``, with and without the heading source
   (``heading_drift = 0.012``): correct / wrong (truth radius) and
   wrong-pose loops proposed and reaching the back end, back-end figures, ATE.
8. With ``--heading-seeds``: ``ds_filter`` on ``fs``'s default hypotheses of each seed at each
   ``--heading-rates`` value of ``heading_drift`` (other settings the defaults): correct kept,
   wrong reaching the back end, and kept loops whose heading is more than 1 rad off the
   reference's (a reversed revisit matched the same way round).

Writes ``DIR/bench_ds.json``, ``DIR/ds_cluster_hypotheses.csv``, ``DIR/ds_masses.png`` (the masses of
every hypothesis before and after evidence, the layout of the paper's Fig. 8) and ``DIR/bench_ds.md``.

Usage::

    python scripts/bench_ds.py --out results/bench_ds [--short-frames 300] \
        [--lip6 /work/shared/data/lip6_outdoor] [--seeds 0 1 2 3 4 5 --skip table shortlist fs process]
        [--process-seeds 0 1 2 --skip table shortlist fs process]
        [--heading-seeds 0 3 4 5 --heading-rates 0 0.03 0.05 --skip table shortlist fs process]
    python scripts/bench_ds.py --out DIR --short-frames 692 --skip table fs process \
        [--shortlist-lip6 /work/shared/data/lip6_outdoor] --shortlists fs:40 words:40 words:80

The shortlist comparison keeps each all-pairs run in ``DIR`` (``synthetic_<frames>_all_pairs.json``,
``lip6_all_pairs.json``: 3 and 9 CPU minutes) and reuses it; delete the file to measure it again.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # comparable timings on shared cores; before numpy is imported

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import loopgraph  # noqa: E402
from loopgraph.backend.pipeline import run_frontend  # noqa: E402
from loopgraph.eval.plots import plot_mass_bars  # noqa: E402
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets import load_sequence  # noqa: E402
from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate, self_similar_pairs  # noqa: E402
from loopgraph.frontend.methods import make_method  # noqa: E402

COLUMNS = (
    "query", "match", "label", "accepted", "similarity", "neighbours",
    "before_h", "before_not_h", "before_theta", "after_h", "after_not_h", "after_theta", "support",
)  # fmt: skip


def _labels(pairs: np.ndarray, truth: np.ndarray, twins: np.ndarray, slack: int = 3) -> list[str]:
    """``correct`` / ``twin`` / ``other`` per ``(query, match)``."""
    out = []
    for q, m in pairs:
        if truth[q, m]:
            out.append("correct")
        elif len(twins) and np.any((np.abs(twins[:, 0] - q) <= slack) & (np.abs(twins[:, 1] - m) <= slack)):
            out.append("twin")
        else:
            out.append("other")
    return out


def ds_cluster_table(sequence, options: dict) -> tuple[list[dict], dict]:
    """Every ds-cluster hypothesis with its masses, and counts per label."""
    method = make_method("ds-cluster", options)
    tick = time.perf_counter()
    front = run_frontend(sequence, method)
    seconds = time.perf_counter() - tick
    pairs = np.array([(h.query, h.match) for h in method.hypotheses], dtype=int).reshape(-1, 2)
    labels = _labels(pairs, sequence.loop_truth, self_similar_pairs(sequence))
    rows = []
    for h, ok, label in zip(method.hypotheses, method.accepted, labels, strict=True):
        e = h.evidence
        masses = {c: e["ds_" + c] for c in COLUMNS[6:12]}
        rows.append({
            "query": h.query, "match": h.match, "label": label, "accepted": int(ok),
            "similarity": e["similarity"], "neighbours": int(e["neighbours"]), **masses,
            "support": e["ds_support"],
        })  # fmt: skip
    counts = {
        f"{label}_{kind}": sum(1 for r in rows if r["label"] == label and (kind == "all" or r["accepted"]))
        for label in ("correct", "twin", "other")
        for kind in ("all", "accepted")
    }
    counts.update(seconds=round(seconds, 2), pairs_measured=method.pairs_measured)
    counts["accepted"] = len(front.hypotheses)
    return rows, counts


def _compare(reference: set, ours: set, slack: int = 3) -> dict:
    """Reference pairs missing from ``ours``: exactly, and with none of ours within ``slack`` frames."""
    lost = reference - ours
    mine = np.array(sorted(ours), dtype=int).reshape(-1, 2)
    # prototypes move by a frame or two when the clusters differ: the same loop within `slack` frames
    beyond = sorted(
        [int(q), int(m)]
        for q, m in lost
        if not np.any((np.abs(mine[:, 0] - q) <= slack) & (np.abs(mine[:, 1] - m) <= slack))
    )
    return {"lost_exactly": len(lost), "lost_within_3_frames": beyond, "extra": len(ours - reference)}


def _run_ds_cluster(frames: list, options: dict) -> tuple[dict, set]:
    """One ds-cluster pass over ``frames``: its figures and the accepted ``(query, match)`` pairs."""
    method = make_method("ds-cluster", options)
    tick, cpu = time.perf_counter(), time.process_time()
    for frame in frames:
        method.observe(frame)
    kept = method.finish()
    seconds, cpu = time.perf_counter() - tick, time.process_time() - cpu
    figures = {"seconds": round(seconds, 2), "cpu_seconds": round(cpu, 2),
               "pairs_measured": method.pairs_measured, "hypotheses": len(method.hypotheses),
               "accepted": len(kept)}  # fmt: skip
    return figures, {(h.query, h.match) for h in kept}


def shortlist_variants(specs: list[str]) -> dict[str, dict]:
    """``{"shortlist_fs_40": {"shortlist": 40, "shortlist_index": "fs"}, ...}`` of ``INDEX:N`` specs."""
    out = {}
    for spec in specs:
        index, _, n = spec.partition(":")
        out[f"shortlist_{index}_{n}"] = {"shortlist": int(n), "shortlist_index": index}
    return out


def shortlist_vs_all(frames: list, variants: dict[str, dict], reference: Path | None = None) -> dict:
    """Accepted hypotheses and time (wall, CPU [s]) of each shortlist variant against all pairs.

    ``frames``: the sequence's frames, read or rendered once, outside the timing. ``variants``:
    name -> ds-cluster options. ``reference``: a JSON file keeping the all-pairs run (figures and
    accepted pairs; it takes about 9 CPU minutes on Lip6): read when it exists, else written.
    """
    out: dict = {"frames": len(frames)}
    if reference is not None and reference.exists():
        stored = json.loads(reference.read_text())
        out["all_pairs"], truth = stored["figures"], {tuple(p) for p in stored["accepted"]}
    else:
        out["all_pairs"], truth = _run_ds_cluster(frames, {"shortlist": 0})
        if reference is not None:
            text = json.dumps({"figures": out["all_pairs"], "accepted": sorted(truth)})
            atomic_write_text(reference, text + "\n")
    print("all_pairs", out["all_pairs"], flush=True)
    for name, options in variants.items():
        out[name], accepted = _run_ds_cluster(frames, options)
        out[name].update(_compare(truth, accepted))
        # CPU time: the method runs on one thread, and other jobs on the machine do not count
        out[name]["speedup"] = round(out["all_pairs"]["cpu_seconds"] / out[name]["cpu_seconds"], 2)
        print(name, out[name], flush=True)
    return out


def _process_figures(config: dict) -> dict:
    result = loopgraph.process("synthetic", config=config)
    m = result.metrics
    keys = (
        "loops_proposed", "loops_accepted", "loop_true_positives", "loop_false_positives", "loop_precision",
        "loop_recall", "ate_rmse_odometry", "ate_rmse_optimized", "ate_ratio", "seconds",
    )  # fmt: skip
    figures = {k: m.get(k) for k in keys}
    truth = result.sequence.loop_truth
    reaching = [(h.query, h.match) for h in result.run.hypotheses]
    figures["wrong_reaching_backend"] = sum(1 for q, m_ in reaching if not truth[q, m_])
    figures["correct_reaching_backend"] = sum(1 for q, m_ in reaching if truth[q, m_])
    proposed = result.run.proposed if result.run.proposed is not None else result.run.hypotheses
    figures["correct_proposed"] = sum(1 for h in proposed if truth[h.query, h.match])
    figures["wrong_proposed"] = len(proposed) - figures["correct_proposed"]
    for name, loops in (("proposed", proposed), ("reaching_backend", result.run.hypotheses)):
        figures[f"wrong_pose_{name}"] = _wrong_poses(loops, result.run.ground_truth)
    figures["loop_wrong_pose"] = m.get("loop_wrong_pose")
    return figures


def _wrong_poses(loops, reference: np.ndarray) -> int | None:
    """Loops whose relative pose is off the reference by > 0.5 m or 0.1 rad; None without poses."""
    from loopgraph.eval.loop_metrics import wrong_pose_count

    if any(h.T_match_query is None or np.shape(h.T_match_query) != (3, 3) for h in loops):
        return None
    return wrong_pose_count(loops, reference)


# laser-bayes's gate before the heading-bias correction (issue 20): the run that made the map worse
WIDE_GATE = {"odometry_sigma_xy_quadratic": 0.0003, "odometry_bias_correction": False}
PROCESS_RUNS = (
    ("laser-bayes", {}, "none", {}),
    ("laser-bayes", {}, "ds", {}),
    ("laser-bayes", {}, "ds", {"belief": "icp_inlier_fraction"}),
    ("laser-bayes", WIDE_GATE, "none", {}),
    ("laser-bayes", WIDE_GATE, "ds", {"belief": "icp_inlier_fraction"}),
    ("laser-bayes", {}, "ds", {"belief": "icp_inlier_fraction", "heading_drift": 0.012}),
    ("laser-bayes", WIDE_GATE, "ds", {"belief": "icp_inlier_fraction", "heading_drift": 0.012}),
    ("fs", {}, "none", {}),
    ("fs", {}, "ds", {}),
)


def process_table(seeds: list[int]) -> list[dict]:
    """``PROCESS_RUNS`` through ``loopgraph.process`` on each seed (default back end)."""
    rows = []
    for seed in seeds:
        for method, options, name, filter_options in PROCESS_RUNS:
            config = {"method": {"name": method, **options}, "filter": {"name": name, **filter_options},
                      "dataset": {"seed": seed}}  # fmt: skip
            row = {"seed": seed, "method": method, "method_options": options, "filter": name,
                   "filter_options": filter_options, **_process_figures(config)}  # fmt: skip
            rows.append(row)
            print("process", json.dumps(row), flush=True)
    return rows


def fs_with_filter(min_scores: list[float]) -> list[dict]:
    rows = []
    for min_score in min_scores:
        for name in ("none", "ds"):
            config = {"method": {"name": "fs", "min_score": min_score}, "filter": {"name": name}}
            rows.append({"min_score": min_score, "filter": name, **_process_figures(config)})
    return rows


def filter_sweep(sequence) -> list[dict]:
    """``ds_filter`` on ``fs``'s default hypotheses over a grid of its parameters (odometry on / off)."""
    import itertools

    from loopgraph.frontend.datasets.synthetic import odometry_poses
    from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, ds_filter

    hypotheses = run_frontend(sequence, make_method("fs")).hypotheses
    truth = np.array([sequence.loop_truth[h.query, h.match] for h in hypotheses])
    odometry = odometry_poses(SyntheticConfig())
    rows = []
    grid = itertools.product((0.0, 0.98, 0.99), (10.0, 20.0), (0.9, 0.95), (0.15, 0.0))
    for floor, d_th, threshold, drift in grid:
        config = DsFilterConfig(d_th=d_th, threshold=threshold, score_floor=floor, odometry_drift=drift)
        passed = ds_filter(hypotheses, config, odometry).passed
        rows.append({"score_floor": floor, "d_th": d_th, "threshold": threshold, "odometry_drift": drift,
                     "correct_kept": int((passed & truth).sum()), "correct": int(truth.sum()),
                     "wrong_kept": int((passed & ~truth).sum()), "wrong": int((~truth).sum())})  # fmt: skip
    return rows


def seed_table(seeds: list[int], tolerances=(0.5, 0.75), offsets=(None, 1.0)) -> list[dict]:
    """``ds_filter`` on ``fs``'s default hypotheses of each seed: cycle tolerance x group selection
    x offset consensus (only with group selection)."""
    from loopgraph.frontend.datasets.synthetic import odometry_poses
    from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, ds_filter

    rows = []
    for seed in seeds:
        config = SyntheticConfig(seed=seed)
        sequence = generate(config)
        hypotheses = run_frontend(sequence, make_method("fs")).hypotheses
        truth = np.array([sequence.loop_truth[h.query, h.match] for h in hypotheses], dtype=bool)
        odometry = odometry_poses(config)
        variants = [(False, None)] + [(True, offset) for offset in offsets]
        for tolerance in tolerances:
            for groups, offset in variants:
                filter_config = DsFilterConfig(
                    cycle_tolerance=tolerance, group_selection=groups, offset_tolerance=offset
                )
                passed = ds_filter(hypotheses, filter_config, odometry).passed
                rows.append({"seed": seed, "cycle_tolerance": tolerance, "group_selection": groups,
                             "offset_tolerance": offset,
                             "correct_kept": int((passed & truth).sum()), "correct": int(truth.sum()),
                             "wrong_kept": int((passed & ~truth).sum())})  # fmt: skip
        print("seed", seed, rows[-len(variants) * len(tolerances) :], flush=True)
    return rows


def heading_table(seeds: list[int], rates: list[float]) -> list[dict]:
    """``ds_filter`` on ``fs``'s default hypotheses of each seed at each ``heading_drift`` [rad/m]."""
    from loopgraph.frontend.datasets.synthetic import odometry_poses
    from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, ds_filter
    from loopgraph.frontend.geometry import relative, se2_params

    rows = []
    for seed in seeds:
        config = SyntheticConfig(seed=seed)
        sequence = generate(config)
        hypotheses = run_frontend(sequence, make_method("fs")).hypotheses
        pairs = np.array([(h.query, h.match) for h in hypotheses], dtype=int).reshape(-1, 2)
        truth = np.array([sequence.loop_truth[q, m] for q, m in pairs], dtype=bool)
        reference = np.asarray([f.ground_truth for f in sequence.frames])
        measured = se2_params(np.stack([h.T_match_query for h in hypotheses]))[:, 2]
        true_heading = se2_params(relative(reference[pairs[:, 1]], reference[pairs[:, 0]]))[:, 2]
        flipped = np.abs(np.angle(np.exp(1j * (measured - true_heading)))) > 1.0
        for rate in rates:
            passed = ds_filter(hypotheses, DsFilterConfig(heading_drift=rate), odometry_poses(config)).passed
            rows.append({"seed": seed, "heading_drift": rate, "correct_kept": int((passed & truth).sum()),
                         "correct": int(truth.sum()), "wrong_kept": int((passed & ~truth).sum()),
                         "heading_off_kept": int((passed & flipped).sum())})  # fmt: skip
            print("heading", rows[-1], flush=True)
    return rows


def lip6(path: str) -> dict:
    tick = time.perf_counter()
    result = loopgraph.detect(path, method="ds-cluster", tolerance=10, min_gap=40)
    seconds = time.perf_counter() - tick
    return {"metrics": result.metrics, "seconds": round(seconds, 1)}


def _markdown(report: dict) -> str:
    """The report's sections that ran (``--skip`` leaves the others out)."""
    lines = ["# bench_ds", ""]
    for key in ("ds_cluster", "ds_cluster_images_only", "shortlist", "shortlist_lip6"):
        if key in report:
            lines.append(f"{key}: {json.dumps(report[key])}")
    if "fs" in report:
        lines += [
            "",
            "| min_score | filter | correct proposed | wrong proposed | correct to back end | "
            "wrong to back end | back-end FP | ATE [m] | ATE ratio |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        cells = ("min_score", "filter", "correct_proposed", "wrong_proposed", "correct_reaching_backend",
                 "wrong_reaching_backend", "loop_false_positives")  # fmt: skip
        for r in report["fs"]:
            row = [str(r[c]) for c in cells] + [f"{r['ate_rmse_optimized']:.3f}", f"{r['ate_ratio']:.3f}"]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    if "process_ds_cluster" in report:
        lines.append(f"process ds-cluster: {json.dumps(report['process_ds_cluster'])}")
    if "lip6" in report:
        lines.append(f"lip6 ds-cluster detect: {json.dumps(report['lip6'])}")
    if report.get("seeds"):
        lines += ["", "| seed | cycle_tolerance | group selection | offset tolerance | correct kept | "
                  "wrong to back end |", "|---|---|---|---|---|---|"]  # fmt: skip
        for r in report["seeds"]:
            share = 100 * r["correct_kept"] / max(r["correct"], 1)
            kept = f"{r['correct_kept']}/{r['correct']} ({share:.1f} %)"
            groups = "on" if r["group_selection"] else "off"
            offset = r.get("offset_tolerance")
            lines.append(
                f"| {r['seed']} | {r['cycle_tolerance']} | {groups} | {offset} | {kept} | {r['wrong_kept']} |"
            )
    if report.get("process"):
        cells = ("correct_proposed", "wrong_proposed", "wrong_pose_proposed", "correct_reaching_backend",
                 "wrong_reaching_backend", "wrong_pose_reaching_backend", "loops_accepted",
                 "loop_false_positives", "loop_wrong_pose")  # fmt: skip
        lines += ["", "| seed | method | filter | " + " | ".join(cells) + " | ATE odometry | ATE | ratio |",
                  "|---" * (len(cells) + 6) + "|"]  # fmt: skip
        for r in report["process"]:
            method = r["method"] + (" (wide gate)" if r["method_options"] else "")
            name = r["filter"] + "".join(f" {k}={v}" for k, v in r["filter_options"].items())
            ate = f"{r['ate_rmse_odometry']:.3f} | {r['ate_rmse_optimized']:.3f} | {r['ate_ratio']:.3f}"
            lines.append(
                f"| {r['seed']} | {method} | {name} | " + " | ".join(str(r[c]) for c in cells) + f" | {ate} |"
            )
    if report.get("heading"):
        lines += ["", "| seed | heading_drift | correct kept | wrong to back end | heading off > 1 rad |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for r in report["heading"]:
            lines.append(f"| {r['seed']} | {r['heading_drift']} | {r['correct_kept']}/{r['correct']} | "
                         f"{r['wrong_kept']} | {r['heading_off_kept']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    cv2.setNumThreads(1)  # one thread, so that CPU time is the method's work, not OpenCV's idle spinning
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--short-frames", type=int, default=300)
    parser.add_argument("--min-scores", type=float, nargs="+", default=[0.985, 0.95])
    parser.add_argument("--lip6", default=None, help="Lip6 Outdoor folder (optional, slow)")
    parser.add_argument(
        "--shortlist-lip6", default=None, help="Lip6 Outdoor folder: shortlist against all pairs there (slow)"
    )
    parser.add_argument(
        "--shortlists", nargs="+", default=["fs:40", "fs:10", "words:40"], metavar="INDEX:N",
        help="shortlist variants against all pairs (shortlist_index:shortlist)",
    )  # fmt: skip
    parser.add_argument("--skip", nargs="*", default=[], choices=["table", "shortlist", "fs", "process"])
    parser.add_argument("--seeds", type=int, nargs="*", default=[], help="seeds of the DS filter's table")
    parser.add_argument(
        "--process-seeds", type=int, nargs="*", default=[], help="seeds of the end-to-end table"
    )
    parser.add_argument("--heading-seeds", type=int, nargs="*", default=[], help="seeds of the heading table")
    parser.add_argument("--heading-rates", type=float, nargs="*", default=[0.0, 0.05], help="[rad/m]")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    sequence = generate(SyntheticConfig())
    report: dict = {}
    if "table" not in args.skip:
        rows, report["ds_cluster"] = ds_cluster_table(sequence, {})
        _, report["ds_cluster_images_only"] = ds_cluster_table(sequence, {"odometry_drift": 0.0})
        with open(args.out / "ds_cluster_hypotheses.csv", "w") as out:
            out.write(",".join(COLUMNS) + "\n")
            for r in rows:
                text = (f"{r[c]:.4f}" if isinstance(r[c], float) else str(r[c]) for c in COLUMNS)
                out.write(",".join(text) + "\n")
        plot_mass_bars(
            args.out / "ds_masses.png",
            "ds-cluster on the synthetic world: Dempster-Shafer masses per hypothesis (cf. Fig. 8)",
            np.array([[r["before_h"], r["before_not_h"], r["before_theta"]] for r in rows]).reshape(-1, 3),
            np.array([[r["after_h"], r["after_not_h"], r["after_theta"]] for r in rows]).reshape(-1, 3),
            [r["label"] for r in rows],
            np.array([bool(r["accepted"]) for r in rows]),
        )
        print("ds-cluster", report["ds_cluster"], "images only", report["ds_cluster_images_only"], flush=True)
    if "shortlist" not in args.skip:
        frames = list(generate(SyntheticConfig(frames=args.short_frames)).frames)
        reference = args.out / f"synthetic_{args.short_frames}_all_pairs.json"
        report["shortlist"] = shortlist_vs_all(frames, shortlist_variants(args.shortlists), reference)
        print("shortlist", report["shortlist"], flush=True)
    if args.shortlist_lip6:
        lip6_frames = list(load_sequence(args.shortlist_lip6)[0].frames)
        reference = args.out / "lip6_all_pairs.json"
        variants = shortlist_variants(args.shortlists)
        report["shortlist_lip6"] = shortlist_vs_all(lip6_frames, variants, reference)
        print("shortlist lip6", report["shortlist_lip6"], flush=True)
    if "fs" not in args.skip:
        report["fs"] = fs_with_filter(args.min_scores)
        print("fs", report["fs"], flush=True)
    if "fs" not in args.skip:
        report["filter_sweep"] = filter_sweep(sequence)
        print("sweep", report["filter_sweep"], flush=True)
    if "process" not in args.skip:
        report["process_ds_cluster"] = _process_figures({"method": {"name": "ds-cluster"}})
        print("process", report["process_ds_cluster"], flush=True)
        images_only = {"method": {"name": "ds-cluster", "odometry_drift": 0.0}}
        report["process_ds_cluster_images_only"] = _process_figures(images_only)
        print("process images only", report["process_ds_cluster_images_only"], flush=True)
    if args.lip6:
        report["lip6"] = lip6(args.lip6)
        print("lip6", report["lip6"], flush=True)
    if args.seeds:
        report["seeds"] = seed_table(args.seeds)
    if args.process_seeds:
        report["process"] = process_table(args.process_seeds)
    if args.heading_seeds:
        report["heading"] = heading_table(args.heading_seeds, args.heading_rates)
    (args.out / "bench_ds.json").write_text(json.dumps(report, indent=2) + "\n")
    (args.out / "bench_ds.md").write_text(_markdown(report))


if __name__ == "__main__":
    main()
