"""Fusion benchmark (issue 18): the fused front end against each single method, front end and end to end.

Datasets: Lip6 Outdoor (images only; Angeli's truth, +-10 frames, matches more than 40 frames
back) and the synthetic world at seeds 0, 1, 2 (+-0 frames, more than 40 back); the calibration
used seeds 10-12 (``scripts/calibrate_methods.py``), never these.

1. Front end. Single methods (``fs``, ``sphere-tsidf``, ``laser-bayes``, ``ds-cluster``) are scored as
   ``loopgraph detect`` scores them (every query's best online candidate). The compositions
   (``appearance``, ``appearance+fs``, ...) are scored on what they hand over: every fused
   hypothesis with its fused support (``FusionMethod.fused``). "Wrong to back end" counts the
   hypotheses a front end decides (a single method's accepted ones, a composition's kept ones) that
   the truth does not hold within the tolerance.
2. End to end (synthetic): each front end's decisions through the back end (``run_pipeline``,
   default ``gnc``): optimised ATE, loop precision / recall (the back end's kept loops, +-0 frames),
   and accepted loops joining twins (within 3 frames, both ends, of a ``self_similar_pairs`` pair).
3. Time per frame of a composition against its parts, measured in one run (``--timing N`` frames).

Member runs are cached (``scripts/fusion_cache.py``) and replayed into ``FusionMethod`` so that
every composition is computed by the method's own code without re-running the members; rows are
cached as JSON under ``CACHE/rows``. Usage::

    .venv/bin/python scripts/bench_fusion.py --cache results/fusion [--seeds 0 1 2] [--lip6] \\
        [--front-only] [--timing 1000] [--out FILE.md]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from fusion_cache import DATASETS, Replay, available, member_cell, replay_frames, replayed_fusion  # noqa: E402

from loopgraph.backend.pipeline import run_frontend, run_pipeline  # noqa: E402
from loopgraph.eval.loop_metrics import evaluate_loops, near_truth, wrong_pose_count  # noqa: E402
from loopgraph.eval.outputs import run_metrics  # noqa: E402
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.evidence.ds_filter import DsFilterConfig  # noqa: E402
from loopgraph.frontend.types import Sequence  # noqa: E402

SINGLES = ("fs", "sphere-tsidf", "laser-bayes", "ds-cluster")
COMPOSITIONS = {
    "lip6": ("appearance", "appearance+fs", "appearance+ds-cluster"),
    "synthetic": (
        "appearance",
        "appearance+fs",
        "appearance+laser-bayes",
        "appearance+fs+laser-bayes",
        "appearance+ds-cluster",
        "appearance+ds-cluster+laser-bayes",
    ),
}
TIMED = ("appearance+fs", "appearance+ds-cluster")  # --timing's compositions
FILTERED = ("fs|ds", "sphere-tsidf|ds", "laser-bayes|ds")  # a single method + the [filter] ds stage
TWIN_FRAMES = 3


def member_cached(method: str, dataset: str, cache: Path) -> bool:
    """Whether the member run is in the cache (the tables show what has been run; ``--run`` runs the rest)."""
    return RUN_MISSING or (cache / "members" / f"{method}__{dataset}.pkl").is_file()


RUN_MISSING = False


def _members(composition: str) -> list[str]:
    return ["sphere-tsidf" if m == "appearance" else m for m in composition.split("+")]


def _cached(path: Path, compute) -> dict:
    if path.is_file():
        return json.loads(path.read_text())
    row = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(row, indent=1) + "\n")
    return row


def _wrong(pairs: list[tuple[int, int]], truth: np.ndarray, tolerance: int) -> tuple[int, int]:
    near = near_truth(truth, tolerance)
    right = sum(bool(near[q, m]) for q, m in pairs)
    return right, len(pairs) - right


def _composite(composition: str, cache: Path, dataset: str):
    """The replayed composition after ``finish`` (its ``fused`` list is filled)."""
    cells = {m: member_cell(m, dataset, cache) for m in _members(composition)}
    name = "appearance" if composition == "appearance" else "fusion"
    method = replayed_fusion(name, cells)
    first = next(iter(cells.values()))
    run_frontend(Sequence(first["name"], replay_frames(first)), method)
    return method, first


def frontend_row(front_end: str, dataset: str, cache: Path) -> dict:
    """R@100P, AUC and the decisions' right / wrong counts of one front end on one dataset."""

    def compute() -> dict:
        _, _, tolerance, min_gap = DATASETS[dataset]
        if "+" not in front_end and front_end != "appearance":
            cell = member_cell(front_end, dataset, cache)
            m = cell["metrics"]
            decided = [h for d in cell["detections"] for h in d.accepted]
            right, wrong = _wrong([(h.query, h.match) for h in decided], cell["truth"], tolerance)
            return {"r100": m["recall_at_100_precision"], "auc": m["pr_auc"], "right": right, "wrong": wrong,
                    "wrong_pose": wrong_pose_count(decided, cell["ground_truth"]),
                    "ms": m["ms_per_frame_mean"]}  # fmt: skip
        method, cell = _composite(front_end, cache, dataset)
        fused = [f.hypothesis for f in method.fused]
        q = np.array([h.query for h in fused], dtype=np.int64)
        mm = np.array([h.match for h in fused], dtype=np.int64)
        s = np.array([h.score for h in fused])
        ev = evaluate_loops(q, mm, s, cell["truth"], tolerance, min_gap).summary()
        kept = method.finish()
        right, wrong = _wrong([(h.query, h.match) for h in kept], cell["truth"], tolerance)
        members = _members(front_end)
        ms = sum(float(np.mean(member_cell(x, dataset, cache)["frame_seconds"])) for x in members)
        conflicts = [h.evidence["fusion_conflict"] for h in kept]
        fusion_ms = 1000 * method.timing["fusion"][0] / len(cell["stamps"])  # the fusion's own finish
        return {"r100": ev["recall_at_100_precision"], "auc": ev["auc"], "right": right, "wrong": wrong,
                "wrong_pose": wrong_pose_count(kept, cell["ground_truth"]),
                "ms": 1000 * ms, "kept_conflict_max": max(conflicts, default=0.0),
                "fusion_ms": fusion_ms}  # fmt: skip

    return _cached(cache / "rows" / f"front__{front_end}__{dataset}.json", compute)


def _twin_joins(accepted: np.ndarray, twins: np.ndarray) -> int:
    if not len(accepted) or twins is None or not len(twins):
        return 0
    dq = np.abs(accepted[:, None, 0] - twins[None, :, 0])
    dm = np.abs(accepted[:, None, 1] - twins[None, :, 1])
    close = (dq <= TWIN_FRAMES) & (dm <= TWIN_FRAMES)
    return int(close.any(axis=1).sum())


def end_to_end_row(front_end: str, dataset: str, cache: Path) -> dict:
    """Optimised ATE, back-end loop precision / recall and twin joins of one front end."""

    def compute() -> dict:
        name, _, stage = front_end.partition("|")
        first = member_cell(_members(name)[0], dataset, cache)
        loop_filter = DsFilterConfig() if stage == "ds" else None
        if "+" not in name and name != "appearance":
            method = Replay(first)
        else:
            cells = {m: member_cell(m, dataset, cache) for m in _members(name)}
            method = replayed_fusion("appearance" if name == "appearance" else "fusion", cells)
        sequence = Sequence(
            first["name"],
            replay_frames(first),
            ("odometry", "ground_truth"),
            first["truth"],
            first["provenance"],
        )
        run = run_pipeline(sequence, method, loop_filter=loop_filter)
        m = run_metrics(sequence, run, 0)
        _, wrong = _wrong([(h.query, h.match) for h in run.hypotheses], first["truth"], 0)
        return {"ate": m["ate_rmse_optimized"], "ate_odometry": m["ate_rmse_odometry"],
                "precision": m["loop_precision"], "recall": m["loop_recall"],
                "to_backend": len(run.hypotheses), "to_backend_wrong": wrong, "accepted": m["loops_accepted"],
                "false_accepted": m["loop_false_positives"],
                "twin_joins": _twin_joins(run.accepted_loops(), first["twins"])}  # fmt: skip

    return _cached(cache / "rows" / f"e2e__{front_end.replace('|', '_')}__{dataset}.json", compute)


def timing_row(composition: str, frames: int, cache: Path) -> dict:
    """One real run of a composition on ``frames`` synthetic frames: its time per frame and its parts'."""

    def compute() -> dict:
        from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate
        from loopgraph.frontend.methods import make_method

        sequence = generate(SyntheticConfig(seed=0, frames=frames))
        method = make_method(composition)
        front = run_frontend(sequence, method)
        n = len(front.frame_seconds)
        # a member's part: its observe calls and its finish (ds-cluster's batch clustering)
        parts = {m: 1000 * float(np.sum(t)) / n for m, t in method.timing.items() if m != "fusion"}
        total = float(front.frame_seconds.sum() + front.finish_seconds)
        own = float(method.timing["fusion"][0])
        return {"frames": n, "composition_ms": 1000 * total / n,
                "observe_ms": 1000 * float(front.frame_seconds.mean()), "parts_ms": parts,
                "parts_sum_ms": sum(parts.values()), "fusion_ms": 1000 * own / n, "fusion_seconds": own,
                "finish_seconds": front.finish_seconds}  # fmt: skip

    return _cached(cache / "rows" / f"time__{composition}__{frames}.json", compute)


def _pct(v) -> str:
    return "" if v is None else f"{100 * v:.1f} %"


def _f(v, digits=3) -> str:
    return "" if v is None else f"{v:.{digits}f}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    parser.add_argument("--lip6", action="store_true")
    parser.add_argument("--timing", type=int, nargs="*", default=[])
    parser.add_argument(
        "--timing-compositions", nargs="+", default=list(TIMED), help="compositions the --timing rows run"
    )
    parser.add_argument("--out", type=Path, help="write the tables (markdown) here")
    parser.add_argument("--run", action="store_true", help="run missing member cells (else skip their rows)")
    parser.add_argument("--front-only", action="store_true", help="the front-end table only (no back end)")
    args = parser.parse_args(argv)
    global RUN_MISSING
    RUN_MISSING = args.run
    lines = []
    datasets = (["lip6"] if args.lip6 else []) + [f"synthetic-{s}" for s in args.seeds]
    lines += ["## Front end", "",
              "| dataset | front end | R@100P | AUC | right / wrong to back end | wrong pose "
              "| ms / frame (members) | fusion's own ms / frame | largest conflict kept |",
              "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for dataset in datasets:
        kind = "lip6" if dataset == "lip6" else "synthetic"
        for front_end in (*[m for m in SINGLES if available(m, dataset)], *COMPOSITIONS[kind]):
            if not all(member_cached(m, dataset, args.cache) for m in _members(front_end)):
                continue
            tick = time.perf_counter()
            r = frontend_row(front_end, dataset, args.cache)
            print(
                f"front {front_end} {dataset} {time.perf_counter() - tick:.1f} s", file=sys.stderr, flush=True
            )
            lines.append(f"| {dataset} | {front_end} | {_pct(r['r100'])} | {_f(r['auc'])} | "
                         f"{r['right']} / {r['wrong']} | {_f(r.get('wrong_pose'), 0)} | {_f(r['ms'], 1)} | "
                         f"{_f(r.get('fusion_ms'), 2)} | "
                         f"{_f(r.get('kept_conflict_max'), 3)} |")  # fmt: skip
    lines += ["", "## End to end (synthetic, gnc back end)", "",
              "| dataset | front end | ATE [m] (odometry) | loop precision | loop recall "
              "| to back end (wrong) | accepted (wrong) | twin joins |",
              "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for dataset in datasets:
        if dataset == "lip6" or args.front_only:
            continue
        for front_end in (*SINGLES, *FILTERED, *COMPOSITIONS["synthetic"]):
            if not all(member_cached(m, dataset, args.cache) for m in _members(front_end.split("|")[0])):
                continue
            tick = time.perf_counter()
            r = end_to_end_row(front_end, dataset, args.cache)
            print(
                f"e2e {front_end} {dataset} {time.perf_counter() - tick:.1f} s", file=sys.stderr, flush=True
            )
            lines.append(f"| {dataset} | {front_end} | {_f(r['ate'])} ({_f(r['ate_odometry'])}) | "
                         f"{_f(r['precision'])} | {_f(r['recall'])} | "
                         f"{r['to_backend']} ({r['to_backend_wrong']}) | "
                         f"{r['accepted']} ({r['false_accepted']}) | {r['twin_joins']} |")  # fmt: skip
    if args.timing:
        lines += ["", "## Time per frame (synthetic seed 0, one run each, observe + finish)", "",
                  "| composition | frames | composition ms / frame | parts ms / frame (inside the run) "
                  "| sum of parts | fusion's own (finish) ms / frame |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for frames in args.timing:
            for composition in args.timing_compositions:
                r = timing_row(composition, frames, args.cache)
                parts = ", ".join(f"{k} {v:.1f}" for k, v in r["parts_ms"].items())
                lines.append(f"| {composition} | {r['frames']} | {r['composition_ms']:.1f} | {parts} | "
                             f"{r['parts_sum_ms']:.1f} | {r['fusion_ms']:.2f} |")  # fmt: skip
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        atomic_write_text(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
