"""ATE, RPE and KITTI drift of an estimated trajectory against a reference (``loopgraph.evaluate``).

The figures equal evo's (``evo_ape`` / ``evo_rpe`` with the same alignment, delta and
association settings).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from loopgraph.frontend.types import Trajectory

__all__ = ["evaluate", "evaluate_pair"]


def evaluate(
    est: str | Path | Trajectory,
    ref: str | Path | Trajectory,
    *,
    format: str | None = None,
    ref_format: str | None = None,
    est_times: str | Path | None = None,
    ref_times: str | Path | None = None,
    max_diff: float = 0.01,
    offset: float = 0.0,
    align: str = "se3",
    n_to_align: int | None = None,
    delta: float = 1.0,
    delta_unit: str = "frames",
    all_pairs: bool = False,
) -> dict[str, Any]:
    """ATE, RPE and KITTI drift of an estimate against a reference (equal to evo's).

    ``est`` and ``ref`` are trajectory files (``format``: tum, kitti, euroc; None: told from each
    file as ``loopgraph info`` does, ``ref_format`` defaulting to the estimate's) or
    ``Trajectory`` objects. TUM / EuRoC are associated by time stamp (``max_diff`` [s],
    ``offset`` [s] added to the estimate); KITTI files by index unless both have a times file.
    Returns the dict ``loopgraph evaluate --json`` prints (see ``evaluate_pair``).
    """
    from loopgraph.eval.association import associate
    from loopgraph.eval.trajectory_io import read_trajectory

    told = format is None
    if told:
        format = _trajectory_format(est) if not isinstance(est, Trajectory) else "tum"
    if ref_format is None:
        ref_format = _trajectory_format(ref) if told and not isinstance(ref, Trajectory) else format
    est_t = est if isinstance(est, Trajectory) else read_trajectory(Path(est), format, est_times)
    ref_t = ref if isinstance(ref, Trajectory) else read_trajectory(Path(ref), ref_format, ref_times)
    by_index = format == "kitti" and ref_format == "kitti" and (est_times is None or ref_times is None)
    if by_index and not isinstance(est, Trajectory):
        if len(est_t) != len(ref_t):
            raise ValueError(
                "KITTI files without times files are matched by index but have "
                f"{len(est_t)} and {len(ref_t)} poses"
            )
    else:
        est_t, ref_t = associate(est_t, ref_t, max_diff=max_diff, offset=offset)
    return evaluate_pair(
        est_t,
        ref_t,
        align=align,
        n_to_align=n_to_align,
        delta=delta,
        delta_unit=delta_unit,
        all_pairs=all_pairs,
    )


def _trajectory_format(path: str | Path) -> str:
    """``tum``, ``kitti`` or ``euroc`` as ``loopgraph info`` tells it; tum when it cannot tell."""
    from loopgraph.eval.dataset_info import detect_any_kind

    kind = detect_any_kind(path)
    return kind if kind in ("tum", "kitti", "euroc") else "tum"


def evaluate_pair(est, ref, *, align="se3", n_to_align=None, delta=1.0, delta_unit="frames", all_pairs=False):
    """Every figure of one associated pair of trajectories, as a plain dict.

    Parameters
    ----------
    est, ref : Trajectory
        Associated estimate and reference (equal length N).
    align, n_to_align : see ``eval.alignment.align``.
    delta, delta_unit, all_pairs : see ``eval.metrics.rpe_pairs``.

    Returns
    -------
    dict
        ``ate`` [m], ``rpe`` (translation, [m]), ``rpe_rotation_deg`` [deg]: each a dict of
        rmse, mean, median, std, min, max; ``kitti_drift`` (see ``eval.kitti_drift``)
        computed on the aligned estimate; ``poses`` (N).
    """
    from loopgraph.eval import alignment, metrics
    from loopgraph.eval.kitti_drift import kitti_drift

    if delta_unit == "frames":
        delta = int(delta)
    options = {
        "delta": delta,
        "delta_unit": delta_unit,
        "all_pairs": all_pairs,
        "align": align,
        "n_to_align": n_to_align,
    }
    moved = alignment.align(est, ref, align, n_to_align)
    drift = kitti_drift(moved, ref)
    drift["per_length"] = {str(int(k)): v for k, v in drift["per_length"].items()}
    return {
        "poses": len(est),
        "align": align,
        "ate": metrics.ate(est, ref, align, n_to_align).as_dict(),
        "rpe": metrics.rpe(est, ref, "translation", **options).as_dict(),
        "rpe_rotation_deg": metrics.rpe(est, ref, "rotation_deg", **options).as_dict(),
        "rpe_delta": delta,
        "rpe_delta_unit": delta_unit,
        "kitti_drift": drift,
    }
