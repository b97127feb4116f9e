"""A ``Sequence`` of laser frames from a parsed CARMEN log (``frontend.datasets.carmen``).

Odometry modes of ``carmen_sequence``:

- ``"log"``: the non-anchor ODOM records, sorted by time, associated with each scan by nearest
  timestamp (ties broken towards the record just before the FLASER line). The nearest record is
  an exact match in Intel and ACES, so no interpolation is done. Scans outside the ODOM time span,
  or logs whose stamps are broken (CSAIL), fall back to FLASER's own odom fields (a warning is
  logged). In corrected logs this odometry repeats the reference and does not drift.
- ``"log-increments"``: odometry re-integrated from the in-log increments between the anchor after
  scan k-1 and the record just before scan k (file order, so broken stamps do not matter). This
  recovers the robot's own between-scan odometry and drifts like real odometry.
- ``"reference+noise"``: the reference increments corrupted by ``OdometryNoise``.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from loopgraph.frontend.datasets.carmen import CarmenLaser, CarmenLog, read_carmen
from loopgraph.frontend.datasets.odometry_noise import OdometryNoise, reference_plus_noise
from loopgraph.frontend.geometry import relative, se2, se2_params
from loopgraph.frontend.types import Frame, LaserScan, Sequence

__all__ = [
    "CarmenConfig",
    "CARMEN_LOOP_MIN_GAP",
    "CARMEN_LOOP_RADIUS",
    "beam_angles",
    "carmen_sequence",
    "with_loop_truth",
]

log = logging.getLogger(__name__)

_ODOMETRY_MODES = ("log", "log-increments", "reference+noise")


@dataclass(frozen=True)
class CarmenConfig:
    """How a CARMEN log becomes a ``Sequence`` (the ``[dataset]`` options of a CARMEN run).

    Attributes
    ----------
    odometry : {"log", "log-increments", "reference+noise"}
        Where each frame's odometry comes from (see the module docstring).
    seed : int
        Noise seed for ``"reference+noise"`` (>= 0).
    fov : float or None
        Laser field of view [rad]; None: PARAM ``laser_front_laser_fov`` if present, else pi.
    noise : OdometryNoise
        Error model of ``"reference+noise"`` (ignored by the other modes).
    """

    odometry: str = "log"
    seed: int = 0
    fov: float | None = None
    noise: OdometryNoise = field(default_factory=OdometryNoise)

    def __post_init__(self) -> None:
        if self.odometry not in _ODOMETRY_MODES:
            raise ValueError(f"odometry must be one of {', '.join(_ODOMETRY_MODES)}, got {self.odometry!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.fov is not None and not 0 < float(self.fov) <= 2 * np.pi:
            raise ValueError(f"fov must be in (0, 2 pi] rad, got {self.fov}")
_REPAIR_STEP = 1e-3  # [s] spacing given to a scan stamp that runs backwards


def beam_angles(n: int, fov: float = np.pi) -> np.ndarray:
    """Beam angles of an ``n``-beam CARMEN scan [rad], counter-clockwise from the x axis.

    Start at ``-fov/2``; step ``fov/n`` for even ``n`` (the last beam stops one step short of
    ``+fov/2``) and ``fov/(n-1)`` for odd ``n`` (both ends included). See the module docstring for
    the alignment evidence.

    Returns
    -------
    ndarray, shape (n,)
    """
    if n <= 0:
        raise ValueError(f"beam count must be positive, got {n}")
    step = fov / (n - 1) if n % 2 == 1 and n > 1 else fov / n
    return -fov / 2.0 + step * np.arange(n)


def _stamps_broken(stamps: np.ndarray) -> bool:
    """Stamps unusable as a clock: non-finite, negative, mostly repeated, or often decreasing."""
    if len(stamps) < 2:
        return not np.all(np.isfinite(stamps))
    if not np.all(np.isfinite(stamps)) or np.any(stamps < 0):
        return True
    few_distinct = len(np.unique(stamps)) < 0.9 * len(stamps)
    return few_distinct or np.sum(np.diff(stamps) < 0) > 0.05 * len(stamps)


def _frame_stamps(laser: CarmenLaser) -> tuple[np.ndarray, str, int]:
    """Strictly increasing frame stamps [s], their source, and how many were nudged forward.

    FLASER timestamps when usable, else logger timestamps, else index * 1 s. A usable clock that
    occasionally steps back (Intel: 4 times, by up to 0.86 s) is repaired by moving such a stamp
    to 1 ms after its predecessor.
    """
    for source, stamps in (("timestamp", laser.stamps), ("logger_timestamp", laser.logger_stamps)):
        if not _stamps_broken(stamps):
            out = np.array(stamps, dtype=np.float64)
            repaired = 0
            for k in range(1, len(out)):
                if out[k] <= out[k - 1]:
                    out[k] = out[k - 1] + _REPAIR_STEP
                    repaired += 1
            return out, source, repaired
    return np.arange(len(laser), dtype=np.float64), "index", 0


def _odometry_from_stamps(carmen: CarmenLog) -> tuple[np.ndarray, dict[str, Any]]:
    """(S, 3) odometry by nearest ODOM timestamp, falling back to FLASER's odom fields."""
    front = carmen.front
    fallback = np.array(front.odom)
    valid = ~carmen.odom_anchor
    stamps, lines, poses = carmen.odom[valid, 6], carmen.odom_lines[valid], carmen.odom[valid, :3]
    if len(stamps) == 0 or _stamps_broken(front.stamps) or len(np.unique(stamps)) < 0.5 * len(stamps):
        log.warning(
            "%s: scan or ODOM timestamps are broken; odometry taken from FLASER's odom fields",
            carmen.path,
        )
        return fallback, {"odometry_source": "flaser-odom-fields"}
    out = fallback.copy()
    outside, worst = 0, 0.0
    for k, (t, line) in enumerate(zip(front.stamps, front.lines, strict=True)):
        if not stamps[0] <= t <= stamps[-1]:
            outside += 1
            continue
        pos = np.searchsorted(stamps, t)
        lo, hi = max(pos - 1, 0), min(pos + 1, len(stamps))
        best = stamps[lo:hi][np.argmin(np.abs(stamps[lo:hi] - t))]
        group = np.arange(np.searchsorted(stamps, best, "left"), np.searchsorted(stamps, best, "right"))
        before = group[lines[group] < line]
        # prefer the record logged just before the FLASER line: it carries the scan's stamp
        pick = before[np.argmax(lines[before])] if len(before) else group[np.argmin(lines[group])]
        out[k] = poses[pick]
        worst = max(worst, abs(best - t))
    if outside:
        log.warning(
            "%s: %d scans lie outside the ODOM time span; they use FLASER's odom fields", carmen.path, outside
        )
    return out, {
        "odometry_source": "odom-nearest-stamp",
        "scans_outside_odom": outside,
        "max_stamp_gap": float(worst),
    }


def _odometry_from_increments(carmen: CarmenLog) -> tuple[np.ndarray, dict[str, Any]]:
    """(S, 3) odometry re-integrated from the ODOM increments between consecutive scans.

    The increment into scan k runs from the anchor record after scan k-1 (the corrected pose
    the logger restarted the chain from) to the last plain record before scan k. Without an
    anchor (a raw, uncorrected log) the chain is continuous and starts at scan k-1's record.
    """
    front = carmen.front
    order = np.argsort(carmen.odom_lines, kind="stable")
    lines, poses, anchor = carmen.odom_lines[order], carmen.odom[order, :3], carmen.odom_anchor[order]
    plain_lines, plain_poses = lines[~anchor], poses[~anchor]
    scan_odom = se2(*np.asarray(front.odom).T)
    previous = np.append(-1, front.lines[:-1])
    idx = np.searchsorted(plain_lines, front.lines) - 1
    has_pre = (idx >= 0) & (plain_lines[np.maximum(idx, 0)] > previous) if len(plain_lines) else idx >= 0
    nxt = np.searchsorted(lines, front.lines)
    chain = [scan_odom[0]]
    missing = 0
    for k in range(1, len(front)):
        if not has_pre[k]:
            missing += 1
            chain.append(chain[-1] @ relative(scan_odom[k - 1], scan_odom[k]))
            continue
        j = nxt[k - 1]
        if j < len(lines) and anchor[j]:
            base = se2(*poses[j])
        elif has_pre[k - 1]:
            base = se2(*plain_poses[idx[k - 1]])
        else:
            base = scan_odom[k - 1]
        chain.append(chain[-1] @ relative(base, se2(*plain_poses[idx[k]])))
    if missing:
        log.warning(
            "%s: %d scans have no ODOM record before them; FLASER increments used", carmen.path, missing
        )
    return se2_params(np.array(chain)), {"odometry_source": "odom-increments", "scans_without_odom": missing}


def _max_range(carmen: CarmenLog) -> tuple[float, str]:
    ranges = carmen.front.ranges
    data_max = float(ranges.max() if isinstance(ranges, np.ndarray) else max(r.max() for r in ranges))
    for key in ("laser_front_laser_max_range", "robot_front_laser_max"):
        value = carmen.params.get(key)
        if isinstance(value, float) and value > 0:
            if value >= data_max:
                return value, f"PARAM {key}"
            return data_max, f"data maximum (PARAM {key} = {value:g} is below it)"
    return (data_max, "data maximum") if data_max > 0 else (1.0, "default (all ranges zero)")


def carmen_sequence(
    path: str | Path,
    *,
    odometry: str = "log",
    noise: OdometryNoise | None = None,
    seed: int = 0,
    fov: float | None = None,
    parsed: CarmenLog | None = None,
) -> Sequence:
    """A ``Sequence`` of laser frames from a CARMEN log.

    Parameters
    ----------
    path : path
        ``.log`` or ``.log.gz`` file.
    odometry : {"log", "log-increments", "reference+noise"}
        Where each frame's odometry comes from (see the module docstring).
    noise : OdometryNoise, optional
        Error model for ``"reference+noise"``; default ``OdometryNoise()``.
    seed : int
        Noise seed for ``"reference+noise"``.
    fov : float, optional
        Laser field of view [rad]; default PARAM ``laser_front_laser_fov`` if present, else pi.
    parsed : CarmenLog, optional
        The log already parsed by ``read_carmen(path)`` (so that it is not read, and its
        warnings not logged, twice).

    Returns
    -------
    Sequence
        One frame per FLASER scan: stamp [s] (see ``_frame_stamps``), ``scan``, ``odometry``
        and ``ground_truth`` (the corrected FLASER pose) as (3, 3) poses; ``loop_truth`` None.
        ``provenance`` records the path, odometry mode, noise parameters, seed and repairs.
    """
    if odometry not in _ODOMETRY_MODES:
        raise ValueError(f"odometry must be one of {_ODOMETRY_MODES}, got {odometry!r}")
    carmen = parsed if parsed is not None else read_carmen(path)
    front = carmen.front
    reference = se2(*np.asarray(front.poses).T)
    provenance: dict[str, Any] = {"path": str(carmen.path), "kind": "carmen", "odometry": odometry}
    if odometry == "reference+noise":
        noise = OdometryNoise() if noise is None else noise
        odom_poses = reference_plus_noise(reference, noise, seed)
        provenance.update(noise=dataclasses.asdict(noise), seed=int(seed))
    else:
        build = _odometry_from_stamps if odometry == "log" else _odometry_from_increments
        params, info = build(carmen)
        odom_poses = se2(*params.T)
        provenance.update(info)
    if fov is None:
        fov_param = carmen.params.get("laser_front_laser_fov")
        fov = fov_param if isinstance(fov_param, float) and 0 < fov_param <= 2 * np.pi else np.pi
    max_range, range_source = _max_range(carmen)
    stamps, stamp_source, repaired = _frame_stamps(front)
    if stamp_source != "timestamp" or repaired:
        log.warning("%s: frame stamps from %s, %d moved forward", carmen.path, stamp_source, repaired)
    provenance.update(
        fov=float(fov),
        angles="start -fov/2, step fov/n (n even) or fov/(n-1) (n odd)",
        max_range=max_range,
        max_range_source=range_source,
        stamp_source=stamp_source,
        repairs={
            "stamps_moved_forward": repaired,
            "odom_sorted": carmen.odom_was_sorted,
            "odom_anchor_records": int(carmen.odom_anchor.sum()),
            "odom_descents": carmen.odom_descents,
            "odom_duplicate_stamps": carmen.odom_duplicates,
        },
    )
    angle_cache: dict[int, np.ndarray] = {}
    frames = []
    for k in range(len(front)):
        ranges = front.ranges[k]
        angles = angle_cache.setdefault(len(ranges), beam_angles(len(ranges), fov))
        frames.append(
            Frame(
                index=k,
                stamp=float(stamps[k]),
                scan=LaserScan(ranges=ranges, angles=angles, max_range=max_range),
                odometry=odom_poses[k],
                ground_truth=reference[k],
            )
        )
    name = carmen.path.name.removesuffix(".gz").removesuffix(".log")
    return Sequence(
        name=name,
        frames=tuple(frames),
        sensors=("scan", "odometry", "ground_truth"),
        loop_truth=None,
        provenance=provenance,
    )


CARMEN_LOOP_RADIUS = 3.0
"""Reference positions closer than this are the same place for loop truth [m]."""
CARMEN_LOOP_MIN_GAP = 50
"""Scans closer in the sequence than this never count as a loop (about 25 m of driving)."""


def with_loop_truth(
    sequence: Sequence, radius: float = CARMEN_LOOP_RADIUS, min_gap: int = CARMEN_LOOP_MIN_GAP
) -> Sequence:
    """``sequence`` with ``loop_truth`` derived from its reference (corrected) poses.

    Parameters
    ----------
    sequence : Sequence
        Frames with ``ground_truth``.
    radius : float
        ``loop_truth_from_poses`` radius [m].
    min_gap : int
        ``loop_truth_from_poses`` smallest frame gap.
    """
    from loopgraph.frontend.datasets.loop_truth import loop_truth_from_poses

    positions = np.array([f.ground_truth[:2, -1] for f in sequence.frames])
    truth = loop_truth_from_poses(positions, radius, min_gap)
    provenance = {**sequence.provenance, "loop_truth": {"radius": float(radius), "min_gap": int(min_gap)}}
    return dataclasses.replace(sequence, loop_truth=truth, provenance=provenance)
