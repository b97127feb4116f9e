"""Benchmarks of ``sphere-tsidf`` / ``bovw-tfidf``: Lip6 Outdoor, the synthetic world, end to end.

Usage: ``python scripts/bench_sphere_tsidf.py --out DIR [--groups lip6 density fov synthetic e2e]
[--workers 2]``. Each run is one ``loopgraph.detect`` / ``loopgraph.process`` run folder under
``DIR`` and is skipped when its ``metrics.json`` exists (resumable cache). The script then writes
``docs/benchmarks/sphere_tsidf.md`` (tables) and the ROC / PR figures as PNG under
``docs/benchmarks/`` (gitignored: regenerate them with this script).

Lip6 protocol: Angeli's truth, +-10 frames, matches more than 40 frames back (the issue's).
ROC convention (one scorer, ``eval.loop_metrics``): at each threshold the true positive rate is
TP / queries with a loop and the false positive rate FP / query frames without one (a wrong
match at a revisit counts as a false positive too, so FPR can exceed what the paper would count).
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

LIP6 = "/work/shared/data/lip6_outdoor"
DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks"

# name -> (dataset, method options); verify off everywhere but "best" (the paper has no geometry)
LIP6_RUNS = {
    "lip6-best": {"name": "sphere-tsidf"},
    "lip6-paper": {"name": "sphere-tsidf", "verify": False},
    "lip6-tfidf": {"name": "bovw-tfidf", "verify": False},
    "lip6-siftonly": {"name": "sphere-tsidf", "scoring": "idf", "verify": False},
    "lip6-tfidf-verify": {"name": "bovw-tfidf"},
}
DENSITY_RUNS = {
    "lip6-bins10": {"name": "sphere-tsidf", "verify": False, "bins": 10},
    "lip6-bins40": {"name": "sphere-tsidf", "verify": False, "bins": 40},
}
FOV_RUNS = {f"lip6-fov{f}": {"name": "sphere-tsidf", "fov_deg": float(f)} for f in (40, 90)}
FOV_RUNS |= {f"lip6-paper-fov{f}": {"name": "sphere-tsidf", "verify": False, "fov_deg": float(f)}
             for f in (40, 90)}
SYN_RUNS = {
    "syn-tsidf": {"name": "sphere-tsidf", "verify": False},
    "syn-tfidf": {"name": "bovw-tfidf", "verify": False},
    "syn-siftonly": {"name": "sphere-tsidf", "scoring": "idf", "verify": False},
    "syn-best": {"name": "sphere-tsidf"},
}
E2E_SEEDS = (0, 1, 2)


def _detect(out: Path, dataset: str, method: dict, tolerance: int, min_gap: int) -> str:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import loopgraph

    if not (out / "metrics.json").exists():
        loopgraph.detect(dataset, config={"method": method}, tolerance=tolerance, min_gap=min_gap,
                         out=out, overwrite=True)
    return out.name


def _process(out: Path, method: dict, seed: int) -> str:
    import loopgraph

    if not (out / "metrics.json").exists():
        loopgraph.process("synthetic", config={"method": method}, dataset_options={"seed": seed},
                          out=out, overwrite=True)
    return out.name


def _roc(run: Path, truth: np.ndarray, tolerance: int, min_gap: int, exclude=()):
    """``(fpr, tpr, evaluation)`` of a detect run folder under the one scoring convention.

    ``exclude``: query frames left out entirely (their candidates and their true loops).
    """
    from loopgraph.eval.loop_metrics import evaluate_loops, read_scores_csv

    q, m, score = read_scores_csv(run / "detections.csv")
    keep = ~np.isin(q, np.asarray(list(exclude), dtype=np.int64))
    truth = np.array(truth, copy=True)
    truth[np.asarray(list(exclude), dtype=np.int64)] = False
    ev = evaluate_loops(q[keep], m[keep], score[keep], truth, tolerance, min_gap)
    queries = len(truth) - (min_gap + 1) - len(set(exclude))  # frames that could have a loop
    negatives = max(queries - ev.queries_with_loops, 1)
    return ev.false_positives / negatives, ev.true_positives / max(ev.queries_with_loops, 1), ev


def _fpr_at(fpr: np.ndarray, tpr: np.ndarray, level: float) -> float:
    """Lowest false positive rate at which the detection rate reaches ``level`` (NaN if never)."""
    ok = tpr >= level
    return float(fpr[ok].min()) if ok.any() else float("nan")


def _plot_roc(path: Path, title: str, curves: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    for label, (fpr, tpr) in curves.items():
        ax.plot(np.r_[0, fpr], np.r_[0, tpr], label=label)
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _metrics(run: Path) -> dict:
    return json.loads((run / "metrics.json").read_text())


def _comparison(out: Path, names: dict, truth, tolerance, min_gap, figure: str, title: str,
                exclude=()) -> list[str]:
    """Table rows (R@100P, AUC, FPR at equal detection rates) and the ROC figure of runs.

    Without ``exclude`` R@100P and AUC are ``loopgraph detect``'s (its ``metrics.json``);
    with it they are recomputed without the excluded queries.
    """
    curves, rows = {}, []
    levels = (0.5, 0.8, 0.9, 0.95)
    for name, label in names.items():
        run = out / name
        if not (run / "detections.csv").exists():
            continue
        fpr, tpr, ev = _roc(run, truth, tolerance, min_gap, exclude)
        curves[label] = (fpr, tpr)
        m = _metrics(run)
        if exclude:
            m = m | {"recall_at_100_precision": ev.recall_at_full_precision, "pr_auc": ev.auc}
        cells = " | ".join(f"{100 * _fpr_at(fpr, tpr, lv):.2f}" for lv in levels)
        # R@100P and AUC as ``loopgraph detect`` wrote them (the CSV's 6 decimals can merge ties)
        rows.append(f"| {label} | {100 * m['recall_at_100_precision']:.2f} | {m['pr_auc']:.4f} | {cells} | "
                    f"{m['ms_per_frame_mean']:.1f} |")
    if curves:
        _plot_roc(DOC / figure, title, curves)
    head = ["| run | R@100P [%] | PR-AUC | " + " | ".join(f"FPR @ TPR {lv:.0%} [%]" for lv in levels)
            + " | ms/frame |", "|---|---:|---:|" + "---:|" * len(levels) + "---:|"]
    return head + rows


def direction_recall(run: Path, seed: int) -> tuple[str, str]:
    """Recall of the accepted loops over revisits driven the same way and the opposite way.

    A query with a true loop is an opposite-direction revisit when its true matches are all more
    than 90 deg off its heading, a same-direction one when they all are within 90 deg (mixed
    queries count in neither); it is found when a correct loop was accepted for it.
    """
    import csv

    from loopgraph.frontend.datasets import load_sequence
    from loopgraph.frontend.geometry import se2_params, wrap_angle

    seq, _ = load_sequence("synthetic", {"seed": seed})
    truth = np.asarray(seq.loop_truth)
    truth = truth & (np.arange(len(truth))[:, None] - np.arange(len(truth))[None, :] > 40)
    heading = np.array([se2_params(f.ground_truth)[2] for f in seq.frames])
    rows = list(csv.DictReader((run / "loops.csv").read_text().splitlines()))
    found = {int(r["query"]) for r in rows if r["accepted"] == "1" and r["correct"] == "1"}
    out = []
    for opposite in (False, True):
        queries = []
        for k in np.flatnonzero(truth.any(axis=1)):
            off = np.abs(wrap_angle(heading[np.flatnonzero(truth[k])] - heading[k])) > np.pi / 2
            if (off.all() if opposite else (~off).all()):
                queries.append(k)
        hit = sum(k in found for k in queries)
        out.append(f"{hit / len(queries):.3f} ({hit}/{len(queries)})" if queries else "-")
    return out[0], out[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--groups", nargs="+", default=["lip6", "density", "fov", "synthetic", "e2e"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    jobs = []
    with ProcessPoolExecutor(args.workers) as pool:
        for group, runs in (("lip6", LIP6_RUNS), ("density", DENSITY_RUNS), ("fov", FOV_RUNS)):
            if group in args.groups:
                jobs += [pool.submit(_detect, out / n, LIP6, m, 10, 40) for n, m in runs.items()]
        if "synthetic" in args.groups:
            jobs += [pool.submit(_detect, out / n, "synthetic", m, 0, 40) for n, m in SYN_RUNS.items()]
        if "e2e" in args.groups:
            jobs += [pool.submit(_process, out / f"e2e-sphere-tsidf-seed{s}", {"name": "sphere-tsidf"}, s)
                     for s in E2E_SEEDS]
        for job in jobs:
            print("done", job.result(), flush=True)
    write_report(out)


def write_report(out: Path) -> None:
    """Write the generated tables to ``out/tables.md`` and into ``docs/benchmarks/sphere_tsidf.md``.

    In the document only the part between the ``<!-- tables -->`` and ``<!-- /tables -->`` markers
    is replaced; the rest (protocol, deviations, analysis) is kept as written.
    """
    from loopgraph.frontend.datasets import load_sequence
    from loopgraph.frontend.datasets.loop_truth import read_loop_matrix

    lines = []
    lip6_truth = read_loop_matrix(Path(LIP6) / "groundtruth_angeli2008.mat")
    lines += ["## Lip6 Outdoor: configurations and scorings", ""]
    lines += _comparison(out, {"lip6-best": "sphere-tsidf, verified (best)",
                               "lip6-paper": "sphere-tsidf, paper (no verification)",
                               "lip6-tfidf": "bovw-tfidf (no verification)",
                               "lip6-siftonly": "SIFT only (idf, no density)",
                               "lip6-tfidf-verify": "bovw-tfidf, verified"},
                         lip6_truth, 10, 40, "sphere_tsidf_lip6_roc.png", "Lip6 Outdoor")
    lines += ["", "## Lip6 Outdoor: ring count (no verification)", ""]
    lines += _comparison(out, {"lip6-bins10": "10 bins", "lip6-paper": "24 bins", "lip6-bins40": "40 bins",
                               "lip6-siftonly": "SIFT only"},
                         lip6_truth, 10, 40, "sphere_tsidf_lip6_bins.png", "Lip6 Outdoor: rings")
    lines += ["", "## Lip6 Outdoor: assumed field of view", ""]
    lines += _comparison(out, {"lip6-fov40": "40 deg, verified", "lip6-best": "60 deg, verified",
                               "lip6-fov90": "90 deg, verified", "lip6-paper-fov40": "40 deg, paper",
                               "lip6-paper": "60 deg, paper", "lip6-paper-fov90": "90 deg, paper"},
                         lip6_truth, 10, 40, "sphere_tsidf_lip6_fov.png", "Lip6 Outdoor: field of view")
    if (out / "syn-tsidf" / "detections.csv").exists():
        seq, _ = load_sequence("synthetic")
        lines += ["", "## Synthetic world (seed 0, truth radius 1.5 m, exact match, > 40 frames back)", ""]
        lines += _comparison(out, {"syn-best": "sphere-tsidf, verified", "syn-tsidf": "sphere-tsidf, paper",
                                   "syn-tfidf": "bovw-tfidf", "syn-siftonly": "SIFT only"},
                             np.asarray(seq.loop_truth), 0, 40, "sphere_tsidf_synthetic_roc.png", "Synthetic")
        from loopgraph.frontend.datasets.synthetic import self_similar_pairs

        twins = set(self_similar_pairs(seq)[:, 0].tolist())
        lines += ["", f"Without the {len(twins)} queries that see a twin place (exact copies: no appearance "
                  "method can tell them apart; the back end's odometry gate does):", ""]
        lines += _comparison(out, {"syn-best": "sphere-tsidf, verified", "syn-tsidf": "sphere-tsidf, paper",
                                   "syn-tfidf": "bovw-tfidf", "syn-siftonly": "SIFT only"},
                             np.asarray(seq.loop_truth), 0, 40, "sphere_tsidf_synthetic_roc_no_twins.png",
                             "Synthetic, no twin queries", exclude=twins)
    e2e = sorted(out.glob("e2e-*"))
    if e2e:
        lines += ["", "## End to end (`loopgraph process synthetic`)", "",
                  "| run | ATE odometry [m] | ATE optimised [m] | ratio | loop precision | loop recall | "
                  "recall, same direction | recall, opposite direction |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for run in e2e:
            if (run / "metrics.json").exists():
                m = _metrics(run)
                same, opposite = direction_recall(run, int(run.name.rsplit("seed", 1)[1]))
                lines.append(f"| {run.name} | {m['ate_rmse_odometry']:.3f} | {m['ate_rmse_optimized']:.3f} | "
                             f"{m['ate_ratio']:.3f} | {m['loop_precision']:.3f} | {m['loop_recall']:.3f} | "
                             f"{same} | {opposite} |")
    text = "\n".join(lines) + "\n"
    (out / "tables.md").write_text(text)
    doc = DOC / "sphere_tsidf.md"
    if doc.exists():
        head, rest = doc.read_text().split("<!-- tables -->", 1)
        tail = rest.split("<!-- /tables -->", 1)[1]
        doc.write_text(f"{head}<!-- tables -->\n{text}<!-- /tables -->{tail}")
    print(text)


if __name__ == "__main__":
    main()
