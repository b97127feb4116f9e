"""CARMEN laser logs (``.log`` / ``.log.gz``): the raw parse.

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

``frontend.datasets.carmen_sequence`` turns a parsed log into a ``Sequence``.
"""

from __future__ import annotations

import gzip
import io
import logging
import math
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from loopgraph.frontend.errors import DataError

__all__ = ["CarmenLaser", "CarmenLog", "parse_carmen_text", "read_carmen"]

log = logging.getLogger(__name__)

# Tags CARMEN loggers write that this reader does not use.
_SKIPPED_TAGS = frozenset(
    "NEFF SYNC TRUEPOS RAWLASER1 RAWLASER2 RAWLASER3 RAWLASER4 ROBOTLASER0 ROBOTLASER1 "
    "LASER3 LASER4 SONAR BUMPER GPSNMEA GPSGGA GPSRMC BASESONAR".split()
)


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
