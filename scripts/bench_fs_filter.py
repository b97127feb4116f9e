"""Where the DS filter's ATE cost on `fs` comes from: oracle, stage by stage, through the default back end.

For each seed of the synthetic world, ``fs``'s front end runs once (its hypotheses, the odometry,
the reference and the place truth are cached in ``--cache``); every variant then decides a subset
of those hypotheses and hands it to the same back end as ``loopgraph.process`` (the run config's
default ``[backend]``, ``backend.pipeline.build_and_solve``), so only the loop set differs:

- ``none``: every hypothesis (unfiltered ``fs``);
- ``oracle``: the hypotheses the place truth (``sequence.loop_truth``, 1.5 m) calls correct;
- ``ds``: ``ds_filter`` with its defaults, and with ``--filter-options`` on top (JSON);
- ``ds -STAGE``: the defaults with one stage switched off (``heading``: ``heading_drift = 0``;
  ``offset``: ``offset_tolerance = None``; ``groups``: ``group_selection = false``; ``cycle``:
  ``cycle_tolerance = None``, which also turns the two after it off);
- ``oracle-heading``: the oracle less its loops whose heading is more than 1 rad off the
  reference's (a reversed revisit matched the same way round: "correct" by place only);
- ``oracle-dropped``: the oracle minus the correct hypotheses ``ds`` drops (isolates what losing
  them costs from what removing the wrong ones gains).

``--backend-options`` replaces the back end's defaults (e.g. ``{"robust": "none"}``: least squares
on every loop handed over) to see whether a figure is the filter's or the back end's. Each line:
correct kept / correct proposed, wrong reaching the back end (place truth), the back
end's kept loops and place-false ones, ATE [m]. With ``--dropped`` also every correct hypothesis
the default filter drops: the stage that dropped it, its support, neighbour count and the truth
distance between its frames; with ``--restore`` the ATE with all of them, each run of them
(``--single``: each one) put back.

Usage::

    python scripts/bench_fs_filter.py --cache results/fs_cache --seeds 1 2 [--dropped] [--restore]
    python scripts/bench_fs_filter.py --cache results/fs_cache --seeds 0 3 4 5 --variants none ds \
        --filter-options '{"OPTION": VALUE}' [--backend-options '{"robust": "gnc"}']
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import pickle  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from loopgraph.backend.pipeline import build_and_solve, run_pipeline  # noqa: E402
from loopgraph.eval.api import as_run_config  # noqa: E402
from loopgraph.eval.metrics import ate_rmse  # noqa: E402
from loopgraph.frontend.datasets import open_dataset  # noqa: E402
from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, cycle_agreement, ds_filter  # noqa: E402
from loopgraph.frontend.evidence.groups import consistency_edges, select_groups  # noqa: E402
from loopgraph.frontend.geometry import relative, se2_params  # noqa: E402
from loopgraph.frontend.methods import make_method  # noqa: E402
from loopgraph.frontend.types import LoopHypothesis  # noqa: E402

STAGES_OFF = {
    "heading": {"heading_drift": 0.0},
    "offset": {"offset_tolerance": None},
    "groups": {"group_selection": False},
    "cycle": {"cycle_tolerance": None},
}


def front_end(seed: int, cache: Path) -> dict:
    """``fs``'s hypotheses on the synthetic world at ``seed``, with what the back end and the truth need."""
    path = cache / f"fs_seed{seed}.pkl"
    if path.exists():
        data = pickle.loads(path.read_bytes())
        data["hypotheses"] = [LoopHypothesis(**fields) for fields in data["hypotheses"]]
        return data
    config = as_run_config({"dataset": {"seed": seed}, "method": {"name": "fs"}})
    sequence = open_dataset(config.dataset)
    run = run_pipeline(sequence, make_method("fs", config.method.options), config.backend)
    data = {
        "seed": seed, "hypotheses": list(run.hypotheses), "odometry": run.odometry, "stamps": run.stamps,
        "reference": run.ground_truth, "loop_truth": np.asarray(sequence.loop_truth, dtype=bool),
        "ate_process": ate_rmse(run.optimized, run.ground_truth),
    }  # fmt: skip
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    # a hypothesis's evidence is a read-only mapping, which pickle refuses: store plain fields
    plain = [{**{f.name: getattr(h, f.name) for f in dataclasses.fields(h)}, "evidence": dict(h.evidence)}
             for h in data["hypotheses"]]  # fmt: skip
    tmp.write_bytes(pickle.dumps({**data, "hypotheses": plain}))
    tmp.replace(path)
    return data


BACKEND: dict = {}
"""``[backend]`` settings on top of the run config's defaults (``--backend-options``)."""


def solved(data: dict, hypotheses: list) -> dict:
    """The back end (``BACKEND``) on ``hypotheses``: ATE [m], loops kept and place-false among them."""
    backend = as_run_config({"backend": BACKEND}).backend
    solution = build_and_solve(data["odometry"], hypotheses, data["stamps"], backend)
    graph, result = solution.graph, solution.result
    kept = [(c.j, c.i) for c, ok in zip(graph.loops, result.loop_accepted, strict=True) if ok]
    truth = data["loop_truth"]
    return {
        "ate": round(ate_rmse(result.poses, data["reference"]), 4),
        "backend_kept": len(kept),
        "backend_false": sum(1 for q, m in kept if not truth[q, m]),
    }


def _counts(data: dict, chosen: np.ndarray) -> dict:
    truth = correct_mask(data)
    return {"correct_kept": int((chosen & truth).sum()), "correct": int(truth.sum()),
            "wrong_kept": int((chosen & ~truth).sum())}  # fmt: skip


def correct_mask(data: dict) -> np.ndarray:
    """Which hypotheses the place truth calls correct, shape (K,)."""
    return np.array([data["loop_truth"][h.query, h.match] for h in data["hypotheses"]], dtype=bool)


def heading_off(data: dict, limit: float = 1.0) -> np.ndarray:
    """Which hypotheses' ``T_match_query`` heading is more than ``limit`` [rad] off the reference's, (K,)."""
    hyps, reference = data["hypotheses"], data["reference"]
    pairs = np.array([(h.query, h.match) for h in hyps], dtype=np.int64).reshape(-1, 2)
    measured = se2_params(np.stack([h.T_match_query for h in hyps]))[:, 2]
    true = se2_params(relative(reference[pairs[:, 1]], reference[pairs[:, 0]]))[:, 2]
    return np.abs(np.angle(np.exp(1j * (measured - true)))) > limit


def filter_config(options: dict) -> DsFilterConfig:
    return dataclasses.replace(DsFilterConfig(), **options)


def passed(data: dict, options: dict) -> np.ndarray:
    return ds_filter(data["hypotheses"], filter_config(options), data["odometry"]).passed


def stage_of_drop(data: dict, options: dict) -> tuple[np.ndarray, list[str]]:
    """The stage at which the filter with ``options`` drops each hypothesis ('' when kept), and supports."""
    hyps, odometry = data["hypotheses"], data["odometry"]
    config = filter_config(options)
    result = ds_filter(hyps, config, odometry)
    support = np.array([e.support for e in result.evidence])
    no_heading = ds_filter(
        hyps, dataclasses.replace(config, heading_drift=0.0, group_selection=False), odometry
    )
    evidence_ok = np.array([e.support >= config.threshold for e in no_heading.evidence])
    threshold_ok = support >= config.threshold
    decided = [h for h, ok in zip(hyps, threshold_ok, strict=True) if ok]
    consistent = cycle_agreement(decided, np.asarray(odometry), config)
    groups_ok = threshold_ok.copy()
    if consistent is not None and decided:
        pairs = np.array([(h.query, h.match) for h in decided], dtype=np.int64)
        agree, oppose = consistency_edges(pairs, config.d_th, consistent)
        groups_ok[threshold_ok] = select_groups(len(pairs), agree, oppose)[0]
    stage = []
    for k in range(len(hyps)):
        if result.passed[k]:
            stage.append("")
        elif not evidence_ok[k]:
            stage.append("evidence")
        elif not threshold_ok[k]:
            stage.append("heading")
        elif not groups_ok[k]:
            stage.append("groups")
        else:
            stage.append("offset")
    return support, stage


def dropped_table(data: dict, options: dict) -> list[dict]:
    """Every correct hypothesis the filter drops: stage, support, neighbours, truth distance [m]."""
    hyps = data["hypotheses"]
    support, stage = stage_of_drop(data, options)
    evidence = ds_filter(hyps, filter_config(options), data["odometry"]).evidence
    truth = correct_mask(data)
    reference = data["reference"]
    rows = []
    for k, h in enumerate(hyps):
        if truth[k] and stage[k]:
            gap = float(np.linalg.norm(reference[h.query][:2, 2] - reference[h.match][:2, 2]))
            rows.append({"query": h.query, "match": h.match, "stage": stage[k],
                         "support": round(support[k], 3), "neighbours": evidence[k].neighbours,
                         "score": round(h.score, 4),
                         "truth_distance": round(gap, 2)})  # fmt: skip
    return rows


def _scored(hypotheses: list, evidence, chosen: np.ndarray) -> list:
    """The ``chosen`` hypotheses with their support as score, as ``ds_filter`` hands its kept ones on."""
    return [dataclasses.replace(h, score=min(max(e.support, 0.0), 1.0))
            for h, e, ok in zip(hypotheses, evidence, chosen, strict=True) if ok]  # fmt: skip


def variants(data: dict, names: list[str], options: dict) -> list[dict]:
    """One line per variant (see the module docstring): the loop set, then the back end on it."""
    hyps = data["hypotheses"]
    truth = correct_mask(data)
    rows = []
    for name in names:
        if name in ("none", "oracle"):
            chosen = truth if name == "oracle" else np.ones(len(hyps), dtype=bool)
            subset = [h for h, ok in zip(hyps, chosen, strict=True) if ok]
        elif name == "oracle-heading":  # without the "correct" loops whose heading is off by > 1 rad
            chosen = truth & ~heading_off(data)
            subset = [h for h, ok in zip(hyps, chosen, strict=True) if ok]
        elif name == "oracle-dropped":  # the filter's set, the method's scores
            chosen = truth & passed(data, options)
            subset = [h for h, ok in zip(hyps, chosen, strict=True) if ok]
        elif name == "ds" or name.startswith("ds-"):
            extra = {} if name == "ds" else STAGES_OFF[name[3:]]
            result = ds_filter(hyps, filter_config({**options, **extra}), data["odometry"])
            chosen, subset = result.passed, list(result.kept)
        else:
            raise SystemExit(f"bench_fs_filter: unknown variant {name!r}")
        row = {"seed": data["seed"], "variant": name, "options": options, **_counts(data, chosen),
               **solved(data, subset)}  # fmt: skip
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def runs_of(frames: np.ndarray, gap: int = 10) -> list[np.ndarray]:
    """Positions of ``frames`` (sorted, shape (K,)), split where two in a row are more than ``gap`` apart."""
    if not len(frames):
        return []
    cuts = np.flatnonzero(np.diff(frames) > gap) + 1
    return np.split(np.arange(len(frames)), cuts)


def restored(data: dict, options: dict, single: bool = False) -> list[dict]:
    """The filter's set plus all the correct hypotheses it drops, then each run of them (each one
    alone with ``single``), scored by their support: the ATE each costs, and which stage dropped it."""
    hyps = data["hypotheses"]
    result = ds_filter(hyps, filter_config(options), data["odometry"])
    support, stage = stage_of_drop(data, options)
    dropped = np.flatnonzero(correct_mask(data) & ~result.passed)
    dropped = dropped[np.argsort([hyps[k].query for k in dropped], kind="stable")]
    rows = []
    groups = (
        [np.array([k]) for k in range(len(dropped))]
        if single
        else runs_of(np.array([hyps[k].query for k in dropped]))
    )
    for run in [np.arange(len(dropped))] + groups:
        chosen = result.passed.copy()
        chosen[dropped[run]] = True
        row = {"seed": data["seed"], "restored": [(hyps[k].query, hyps[k].match) for k in dropped[run]],
               "stages": sorted({stage[k] for k in dropped[run]}), **_counts(data, chosen),
               **solved(data, _scored(hyps, result.evidence, chosen))}  # fmt: skip
        rows.append(row)
        print("restored", json.dumps(row), flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, required=True, help="folder of the cached front ends")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    parser.add_argument(
        "--variants",
        nargs="+",
        default=["none", "oracle", "ds", "oracle-dropped"] + [f"ds-{s}" for s in STAGES_OFF],
    )
    parser.add_argument(
        "--filter-options", type=json.loads, default={}, help="DsFilterConfig settings (JSON)"
    )
    parser.add_argument("--dropped", action="store_true", help="list the correct hypotheses ds drops")
    parser.add_argument("--restore", action="store_true", help="ATE with each run of dropped ones restored")
    parser.add_argument("--single", action="store_true", help="with --restore: each dropped one alone")
    parser.add_argument(
        "--backend-options",
        type=json.loads,
        default={},
        help='[backend] settings (JSON), e.g. {"robust": "gnc"}; default: the run default',
    )
    args = parser.parse_args(argv)
    BACKEND.update(args.backend_options)
    for seed in args.seeds:
        data = front_end(seed, args.cache)
        print(json.dumps({"seed": seed, "hypotheses": len(data["hypotheses"]),
                          "ate_process_unfiltered": round(data["ate_process"], 4)}), flush=True)  # fmt: skip
        variants(data, args.variants, args.filter_options)
        if args.dropped:
            for row in dropped_table(data, args.filter_options):
                print("dropped", json.dumps(row), flush=True)
        if args.restore:
            restored(data, args.filter_options, args.single)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
