"""CARMEN laser logs (``.log`` / ``.log.gz``): the raw parse and a ``Sequence`` built from it.

Format facts measured on the Intel, ACES and CSAIL corrected logs of the shared data folder:

- Scans: ``FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp host logger_timestamp``.
  In these *corrected* logs both pose triples hold the scan-matched pose. Beam angles start at
  ``-fov/2`` counter-clockwise with step ``fov/n`` for even ``n`` (180 beams: -90..+89 deg) and
  ``fov/(n-1)`` for odd ``n`` (361 beams: -90..+90 deg at 0.5 deg, as CSAIL's PARAM
  ``laser_front_laser_resolution 0.5`` / ``fov 3.14159`` say). Evidence: fraction of beam end
  points of scan k+1, moved into scan k's frame with the corrected poses, within 5 cm of scan
  k's points: Intel 0.669 (this rule) vs 0.667 (centred -89.5..89.5) vs 0.665
  (``linspace(-90, 90, 180)``) vs 0.657 (-89..90); ACES 0.558 / 0.553 / 0.548 / 0.536; the
  same order on revisit pairs. A 178 or 182 deg fov, a 360 deg fov or reversed beams all align
  worse (reversed: 0.02).
- No-return beams hold the sensor's saturation value: Intel 81.83 m, ACES 50.0 m, CSAIL 81.91 m
  (CSAIL's PARAM says 50). ``max_range`` is the larger of the data maximum and the PARAM value.
- ``ODOM x y theta tv rv accel timestamp host logger_timestamp``: tv, rv, accel are all zero.
  Right after every FLASER line the logger wrote an *anchor* ODOM record that copies the
  corrected pose with a broken stamp (0, 1e-42, 1.13, ...); the records between two scans chain
  the robot's odometry increments onto the last corrected pose, and the record just before a
  FLASER line carries that scan's exact timestamp. Intel's non-anchor stamps also jitter
  (629 local descents); CSAIL's stamps are printed with 6 significant digits (1.13486e+09), so
  every FLASER and ODOM stamp of the run takes one of 2-3 values.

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
import gzip
import io
import logging
import math
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from frontend.datasets.odometry_noise import OdometryNoise, reference_plus_noise
from frontend.errors import DataError
from frontend.geometry import relative, se2, se2_params
from frontend.types import Frame, LaserScan, Sequence

__all__ = [
    "CarmenLaser",
    "CarmenLog",
    "OdometryNoise",
    "CARMEN_LOOP_MIN_GAP",
    "CARMEN_LOOP_RADIUS",
    "beam_angles",
    "carmen_sequence",
    "with_loop_truth",
    "parse_carmen_text",
    "read_carmen",
    "reference_plus_noise",
]

log = logging.getLogger(__name__)

# Tags CARMEN loggers write that this reader does not use.
_SKIPPED_TAGS = frozenset(
    "NEFF SYNC TRUEPOS RAWLASER1 RAWLASER2 RAWLASER3 RAWLASER4 ROBOTLASER0 ROBOTLASER1 "
    "LASER3 LASER4 SONAR BUMPER GPSNMEA GPSGGA GPSRMC BASESONAR".split()
)
_ODOMETRY_MODES = ("log", "log-increments", "reference+noise")
_REPAIR_STEP = 1e-3  # [s] spacing given to a scan stamp that runs backwards


@dataclass(frozen=True)
class CarmenLaser:
    """All scans of one laser (FLASER front or RLASER rear) in file order.

    Attributes
    ----------
    ranges : ndarray, shape (S, B), or tuple of S ndarrays (B_i,)
        Ranges [m]; a tuple only when the beam count changes between scans.
    poses : ndarray, shape (S, 3)
        Pose fields ``x y theta`` [m, m, rad] (the corrected pose in corrected logs).
    odom : ndarray, shape (S, 3)
        Odometry fields ``odom_x odom_y odom_theta``.
    stamps, logger_stamps : ndarray, shape (S,)
        ``timestamp`` and ``logger_timestamp`` [s] as written.
    lines : ndarray, shape (S,), int
        1-based line numbers in the log.
    """

    ranges: np.ndarray | tuple[np.ndarray, ...]
    poses: np.ndarray
    odom: np.ndarray
    stamps: np.ndarray
    logger_stamps: np.ndarray
    lines: np.ndarray

    def __len__(self) -> int:
        return len(self.stamps)


@dataclass(frozen=True)
class CarmenLog:
    """The raw parse of a CARMEN log.

    Attributes
    ----------
    path : Path
        The file read.
    front : CarmenLaser
        FLASER scans.
    rear : CarmenLaser or None
        RLASER scans, when present.
    odom : ndarray, shape (M, 7)
        ``x y theta tv rv accel timestamp`` of every ODOM record, stably sorted by timestamp
        (anchor records, whose stamps are broken, usually sort first).
    odom_lines : ndarray, shape (M,), int
        Line number of each row of ``odom``.
    odom_anchor : ndarray, shape (M,), bool
        Rows that are the logger's anchor copies of the preceding FLASER pose.
    odom_descents : int
        Non-anchor records whose stamp is below the previous non-anchor record's (file order).
    odom_duplicates : int
        Non-anchor records whose stamp repeats an earlier record's.
    odom_was_sorted : bool
        Whether sorting by time changed the file order.
    params : dict of str to float or str
        PARAM name to value (a float when it parses as one); the last line wins.
    skipped, unknown : dict of str to int
        Lines per known-but-unused tag, and per unknown tag.
    """

    path: Path
    front: CarmenLaser
    rear: CarmenLaser | None
    odom: np.ndarray
    odom_lines: np.ndarray
    odom_anchor: np.ndarray
    odom_descents: int
    odom_duplicates: int
    odom_was_sorted: bool
    params: dict[str, float | str] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)
    unknown: dict[str, int] = field(default_factory=dict)

    @property
    def scan_ranges(self) -> np.ndarray | tuple[np.ndarray, ...]:
        """Front ranges, (S, B) or a tuple of (B_i,) arrays [m]."""
        return self.front.ranges

    @property
    def scan_poses(self) -> np.ndarray:
        """Front pose fields, (S, 3)."""
        return self.front.poses

    @property
    def scan_odom(self) -> np.ndarray:
        """Front odometry fields, (S, 3)."""
        return self.front.odom

    @property
    def scan_stamps(self) -> np.ndarray:
        """Front timestamps as written, (S,) [s]."""
        return self.front.stamps


# --------------------------------------------------------------------------------------------
# Parsing


def _floats(path: Path, line: int, tokens: list[str]) -> list[float]:
    values = []
    for token in tokens:
        try:
            values.append(float(token))
        except ValueError:
            raise DataError(path, f"non-numeric field {token!r}", line) from None
    if not all(map(math.isfinite, values)):
        raise DataError(path, "NaN or inf field", line)
    return values


def _laser_row(path: Path, line: int, text: str) -> tuple[list[float], list[float], float]:
    """(ranges, x y theta ox oy otheta timestamp, logger_timestamp) of one FLASER/RLASER line."""
    tokens = text.split()
    tag = tokens[0]
    if len(tokens) < 2:
        raise DataError(path, f"{tag} line without a beam count", line)
    try:
        n = int(tokens[1])
    except ValueError:
        raise DataError(path, f"{tag} beam count {tokens[1]!r} is not an integer", line) from None
    if n <= 0:
        raise DataError(path, f"{tag} beam count must be positive, got {n}", line)
    # n ranges + 6 pose fields + timestamp, then optionally host and logger_timestamp
    if len(tokens) not in (n + 9, n + 11):
        raise DataError(path, f"{tag} with {n} beams needs {n + 11} fields, got {len(tokens)}", line)
    values = _floats(path, line, tokens[2 : n + 9])
    logger = _floats(path, line, tokens[n + 10 :])[0] if len(tokens) == n + 11 else values[-1]
    if min(values[:n]) < 0:
        raise DataError(path, f"{tag} has a negative range {min(values[:n])}", line)
    return values[:n], values[n:], logger


def _fast_table(rows: list[tuple[int, str]]) -> np.ndarray | None:
    """Numeric fields of well-formed lines (tag and host dropped) via numpy's C parser, or None.

    None sends the caller to the line-by-line parser, which names the offending line.
    """
    try:
        body = "\n".join(_drop_tag_and_host(text) for _, text in rows)
        table = np.loadtxt(io.StringIO(body), ndmin=2, comments=None)
    except (ValueError, IndexError):
        return None
    return table if np.isfinite(table).all() else None


def _drop_tag_and_host(text: str) -> str:
    head, _host, logger = text.rsplit(None, 2)
    return f"{head.split(None, 1)[1]} {logger}"


def _laser_block(path: Path, rows: list[tuple[int, str]]) -> CarmenLaser:
    lines = _frozen(np.array([line for line, _ in rows], dtype=np.int64))
    table = _fast_table(rows)
    n = 0 if table is None else table.shape[1] - 9
    if table is not None and n > 0 and np.all(table[:, 0] == n) and np.all(table[:, 1 : n + 1] >= 0):
        ranges: np.ndarray | tuple[np.ndarray, ...] = _frozen(table[:, 1 : n + 1])
        tail, logger = table[:, n + 1 : n + 8], table[:, n + 8]
    else:
        parsed = [_laser_row(path, line, text) for line, text in rows]
        if len({len(p[0]) for p in parsed}) == 1:
            ranges = _frozen(np.array([p[0] for p in parsed]))
        else:
            ranges = tuple(_frozen(np.array(p[0])) for p in parsed)
        tail = np.array([p[1] for p in parsed], dtype=np.float64).reshape(-1, 7)
        logger = np.array([p[2] for p in parsed], dtype=np.float64)
    return CarmenLaser(
        ranges=ranges,
        poses=_frozen(tail[:, 0:3]),
        odom=_frozen(tail[:, 3:6]),
        stamps=_frozen(tail[:, 6]),
        logger_stamps=_frozen(logger),
        lines=lines,
    )


def _odom_rows(path: Path, rows: list[tuple[int, str]]) -> np.ndarray:
    """(M, 7) ``x y theta tv rv accel timestamp`` of ODOM lines."""
    table = _fast_table(rows) if rows else np.zeros((0, 8))
    if table is not None and table.shape[1] == 8:
        return table[:, :7]
    out = np.zeros((len(rows), 7))
    for k, (line, text) in enumerate(rows):
        tokens = text.split()
        if len(tokens) not in (8, 10):  # without / with host and logger_timestamp
            raise DataError(path, f"ODOM needs 10 fields, got {len(tokens)} (truncated line?)", line)
        out[k] = _floats(path, line, tokens[1:8])
    return out


def _param_value(token: str) -> float | str:
    try:
        value = float(token)
    except ValueError:
        return token
    return value if np.isfinite(value) else token


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


def _anchors(front: CarmenLaser, odom: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """Mask of ODOM records (file order) that copy the pose of the FLASER line before them."""
    anchor = np.zeros(len(odom), dtype=bool)
    if len(odom) == 0:
        return anchor
    nxt = np.searchsorted(lines, front.lines)  # first ODOM after each FLASER line
    next_scan = np.append(front.lines[1:], np.iinfo(np.int64).max)
    for k, idx in enumerate(nxt):
        if idx < len(odom) and lines[idx] < next_scan[k]:
            same_pose = np.array_equal(odom[idx, :3], front.poses[k])
            if same_pose and odom[idx, 6] != front.stamps[k]:
                anchor[idx] = True
    return anchor


def parse_carmen_text(text: str, path: str | Path = "<text>") -> CarmenLog:
    """Parse the text of a CARMEN log.

    Parameters
    ----------
    text : str
        The whole (uncompressed) log.
    path : path
        Name used in error messages and stored in the result.

    Returns
    -------
    CarmenLog

    Raises
    ------
    DataError
        Truncated line (too few fields for its beam count), non-numeric, NaN or inf field,
        beam count <= 0, negative range, or no FLASER line at all.
    """
    path = Path(path)
    rows: dict[str, list[tuple[int, str]]] = {"FLASER": [], "RLASER": [], "ODOM": []}
    params: dict[str, float | str] = {}
    skipped: Counter[str] = Counter()
    unknown: Counter[str] = Counter()
    for line_no, line in enumerate(text.split("\n"), 1):  # not splitlines: latin-1 \x85 is no break
        head = line.split(None, 1)
        if not head:
            continue
        tag = head[0]
        if tag in rows:
            rows[tag].append((line_no, line))
        elif tag == "PARAM":
            tokens = line.split()
            if len(tokens) < 3:
                raise DataError(path, "PARAM line needs a name and a value", line_no)
            params[tokens[1]] = _param_value(tokens[2])
        elif tag.startswith("#"):
            continue
        elif tag in _SKIPPED_TAGS:
            skipped[tag] += 1
        else:
            unknown[tag] += 1
    if not rows["FLASER"]:
        raise DataError(path, "no FLASER line: not a CARMEN laser log")
    if unknown:
        log.warning("%s: skipped lines with unknown tags %s", path, dict(unknown))
    front = _laser_block(path, rows["FLASER"])
    rear = _laser_block(path, rows["RLASER"]) if rows["RLASER"] else None
    odom = _odom_rows(path, rows["ODOM"])
    lines = np.array([line for line, _ in rows["ODOM"]], dtype=np.int64)
    anchor = _anchors(front, odom, lines)
    stamps = odom[~anchor, 6]
    order = np.argsort(odom[:, 6], kind="stable")
    descents = int(np.sum(np.diff(stamps) < 0))
    if np.any(order != np.arange(len(order))):
        log.warning(
            "%s: ODOM records sorted by time (%d anchor copies with broken stamps, %d other descents)",
            path,
            int(anchor.sum()),
            descents,
        )
    return CarmenLog(
        path=path,
        front=front,
        rear=rear,
        odom=_frozen(odom[order]),
        odom_lines=_frozen(lines[order]),
        odom_anchor=_frozen(anchor[order]),
        odom_descents=descents,
        odom_duplicates=int(len(stamps) - len(np.unique(stamps))),
        odom_was_sorted=bool(np.any(order != np.arange(len(order)))),
        params=params,
        skipped=dict(skipped),
        unknown=dict(unknown),
    )


def read_carmen(path: str | Path) -> CarmenLog:
    """Read a CARMEN log, plain or gzip-compressed (detected from the content).

    Parameters
    ----------
    path : path
        ``.log`` or ``.log.gz`` file.

    Returns
    -------
    CarmenLog

    Raises
    ------
    DataError
        Missing file, corrupt or truncated gzip stream, or any problem of ``parse_carmen_text``.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "no such file")
    data = path.read_bytes()
    if data[:2] == b"\x1f\x8b":
        try:
            data = gzip.decompress(data)
        except (gzip.BadGzipFile, EOFError, zlib.error) as exc:
            raise DataError(path, f"corrupt or truncated gzip data ({exc})") from exc
    # latin-1 maps every byte to a character, so stray bytes surface as non-numeric fields
    return parse_carmen_text(data.decode("latin-1"), path)


# --------------------------------------------------------------------------------------------
# Sequence building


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

    Returns
    -------
    Sequence
        One frame per FLASER scan: stamp [s] (see ``_frame_stamps``), ``scan``, ``odometry``
        and ``ground_truth`` (the corrected FLASER pose) as (3, 3) poses; ``loop_truth`` None.
        ``provenance`` records the path, odometry mode, noise parameters, seed and repairs.
    """
    if odometry not in _ODOMETRY_MODES:
        raise ValueError(f"odometry must be one of {_ODOMETRY_MODES}, got {odometry!r}")
    carmen = read_carmen(path)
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
    from frontend.datasets.loop_truth import loop_truth_from_poses

    positions = np.array([f.ground_truth[:2, -1] for f in sequence.frames])
    truth = loop_truth_from_poses(positions, radius, min_gap)
    provenance = {**sequence.provenance, "loop_truth": {"radius": float(radius), "min_gap": int(min_gap)}}
    return dataclasses.replace(sequence, loop_truth=truth, provenance=provenance)
