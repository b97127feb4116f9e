"""``loopgraph process``: detect loops, optimise, derive the topological map, write outputs."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    proc = subparsers.add_parser("process", help="detect loops, optimise, build the topological map")
    proc.add_argument(
        "dataset", help="'synthetic', a dataset folder written by 'simulate', or a CARMEN .log[.gz]"
    )
    proc.add_argument("--method", default=None, help="loop-closure method (default fs)")
    proc.add_argument("--robust", default=None, help="robust back-end option (default gnc)")
    proc.add_argument("--out", required=True, type=Path, help="output folder")
    proc.add_argument("--save", type=Path, default=None, help="also write a rerun recording (.rrd)")
    proc.add_argument(
        "--config", type=Path, default=None, help="TOML run config ([dataset] [method] [backend])"
    )
    proc.add_argument("--seed", type=int, default=None, help="dataset seed (synthetic world, odometry noise)")
    proc.add_argument("--frames", type=int, default=None, help="synthetic world frames")
    proc.add_argument(
        "--odometry", default=None, help="CARMEN odometry: log, log-increments or reference+noise"
    )
    proc.add_argument("--no-progress", action="store_true", help="no progress bar")
    proc.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Process one dataset into an output folder."""
    from loopgraph.backend.pipeline import BackendConfig, run_pipeline
    from loopgraph.eval.config_io import as_plain, load_config
    from loopgraph.eval.outputs import write_outputs
    from loopgraph.eval.progress import ProgressBar
    from loopgraph.frontend.datasets import load_sequence
    from loopgraph.frontend.methods import config_from_mapping, make_method

    config = load_config(args.config) if args.config else {"dataset": {}, "method": {}, "backend": {}}
    dataset_options = dict(config["dataset"])
    for key in ("seed", "frames", "odometry"):
        if getattr(args, key) is not None:
            dataset_options[key] = getattr(args, key)
    method_options = dict(config["method"])
    method_name = args.method or method_options.pop("name", "fs")
    method_options.pop("name", None)
    backend_options = dict(config["backend"])
    if args.robust:
        backend_options["robust"] = args.robust

    sequence, dataset_config = load_sequence(args.dataset, dataset_options)
    method = make_method(method_name, method_options)
    backend = config_from_mapping(BackendConfig, backend_options)
    observers: list = []
    if not args.no_progress:
        observers.append(ProgressBar(len(sequence)))
    recorder = None
    if args.save is not None:
        from loopgraph.eval.recording import RerunRecorder

        args.save.parent.mkdir(parents=True, exist_ok=True)
        recorder = RerunRecorder(args.save)
        observers.append(recorder)

    try:
        run = run_pipeline(sequence, method, backend, observers)
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    effective = {
        "seed": dataset_config.get("seed", 0),
        "dataset": dataset_config,
        "method": {"name": method.name, **as_plain(method.config)},
        "backend": as_plain(backend),
    }
    metrics = write_outputs(args.out, sequence, run, effective)
    if recorder is not None:
        recorder.on_finished({"metrics": metrics, "out": str(args.out)})
    _print_summary(args.out, metrics, args.save)
    return 0


def _print_summary(out: Path, metrics: dict, recording: Path | None) -> None:
    print(f"outputs: {out.resolve()}")
    for key in ("frames", "loops_proposed", "loops_accepted", "places", "seconds"):
        print(f"  {key:22s} {metrics[key]}")
    for key in ("ate_rmse_odometry", "ate_rmse_optimized", "ate_ratio", "loop_precision", "loop_recall"):
        if key in metrics:
            print(f"  {key:22s} {metrics[key]:.4f}")
    if recording is not None:
        print(f"recording: {recording.resolve()}  (open with: loopgraph view {recording})")
