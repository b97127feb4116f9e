"""Loop-closure ground truth: published matrices, pair lists, and truth derived from poses.

Every function returns the project's convention (see ``frontend.types.Sequence``): an ``(N, N)``
boolean matrix with ``truth[i, j]`` True when frame ``i`` (the later query) revisits frame
``j < i``; the diagonal and upper triangle are always False.

Published matrices come in several orientations (lower-triangular, upper-triangular, symmetric).
``normalise_loop_matrix`` folds them with one rule: the unordered pair {i, j} is a loop when either
``M[i, j]`` or ``M[j, i]`` is non-zero, and it is stored at ``[max(i, j), min(i, j)]``. That
transposes an upper-triangular matrix, keeps the lower triangle of a symmetric one, and takes the
union of both triangles of a matrix that is neither (logged as a warning, since it is unusual).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import scipy.io
import scipy.sparse
from scipy.io.matlab import MatReadError
from scipy.spatial import cKDTree

from loopgraph.frontend.datasets.mat_structure import loadable_variables
from loopgraph.frontend.errors import DataError

__all__ = [
    "compare_loop_truth",
    "implied_radius",
    "loop_truth_from_poses",
    "normalise_loop_matrix",
    "read_loop_matrix",
    "read_loop_pairs",
]

log = logging.getLogger(__name__)


def normalise_loop_matrix(matrix: np.ndarray) -> np.ndarray:
    """Fold a square loop matrix of any orientation into the lower-triangular convention.

    Parameters
    ----------
    matrix : array_like, shape (N, N)
        Non-zero entries mark loop pairs; values other than 0 count as True.

    Returns
    -------
    ndarray, shape (N, N), bool
        ``result[i, j]`` True only for ``j < i`` (diagonal dropped).
    """
    m = np.asarray(matrix)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise ValueError(f"loop matrix must be square, got shape {m.shape}")
    n = m.shape[0]
    rows, cols = np.nonzero(m)  # one pass over the matrix; the rest is O(positives)
    off = rows != cols
    rows, cols = rows[off], cols[off]
    below = rows > cols
    if below.any() and not below.all():
        lower_ids = np.sort(rows[below] * n + cols[below])
        mirrored_ids = np.sort(cols[~below] * n + rows[~below])
        if not np.array_equal(lower_ids, mirrored_ids):
            log.warning(
                "loop matrix has %d entries below and %d above the diagonal that do not mirror each "
                "other; taking their union",
                int(below.sum()),
                int((~below).sum()),
            )
    out = np.zeros((n, n), dtype=bool)
    out[np.maximum(rows, cols), np.minimum(rows, cols)] = True
    return out


def _candidate_arrays(contents: dict) -> dict[str, np.ndarray]:
    """The 2-D square numeric variables of a loaded .mat file, densified."""
    found = {}
    for name, value in contents.items():
        if name.startswith("__"):
            continue
        if scipy.sparse.issparse(value):
            if value.shape[0] != value.shape[1]:
                continue  # never densify a non-square matrix: a corrupt one may claim 1e9 rows
            value = value.toarray()
        if not isinstance(value, np.ndarray) or value.dtype.kind not in "biuf":
            continue
        if value.ndim == 2 and value.shape[0] == value.shape[1] and value.shape[0] > 0:
            found[name] = value
    return found


def _describe(contents: dict) -> str:
    parts = []
    for name, value in contents.items():
        if not name.startswith("__"):
            parts.append(f"{name} {getattr(value, 'shape', type(value).__name__)}")
    return ", ".join(parts) or "none"


def read_loop_matrix(path: str | Path, variable: str | None = None) -> np.ndarray:
    """Read a loop-closure ground-truth matrix from a MATLAB ``.mat`` file (v4 to v7).

    Parameters
    ----------
    path : path
        The ``.mat`` file. MATLAB v7.3 files are HDF5, which ``scipy.io`` cannot read; they raise
        ``DataError`` asking for a re-save with ``-v7``.
    variable : str, optional
        Name of the matrix. By default the single 2-D square numeric variable of the file;
        several candidates are an error listing them.

    Returns
    -------
    ndarray, shape (N, N), bool
        Normalised with ``normalise_loop_matrix``: ``truth[i, j]`` True only for ``j < i``.

    Raises
    ------
    DataError
        Missing or unreadable file, no or ambiguous matrix, non-finite entries.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "no such file")
    # a structural check first: scipy's compiled reader can segfault on corrupt MAT-5 bytes
    names = loadable_variables(path, path.read_bytes())
    try:
        contents = scipy.io.loadmat(path, variable_names=names)
    except NotImplementedError as exc:
        raise DataError(
            path, "MATLAB v7.3 (HDF5) file: scipy.io cannot read it; re-save it with -v7"
        ) from exc
    except (ValueError, TypeError, OSError, EOFError, KeyError, IndexError, MatReadError) as exc:
        raise DataError(path, f"not a readable MATLAB .mat file ({exc})") from exc
    except Exception as exc:  # scipy's compiled reader leaks others on corrupt bytes (UnboundLocalError)
        raise DataError(path, f"not a readable MATLAB .mat file ({type(exc).__name__}: {exc})") from exc
    candidates = _candidate_arrays(contents)
    if variable is not None:
        if variable not in candidates:
            raise DataError(
                path, f"no 2-D square numeric variable {variable!r}; variables: {_describe(contents)}"
            )
        matrix = candidates[variable]
    elif len(candidates) == 1:
        matrix = next(iter(candidates.values()))
    elif not candidates:
        raise DataError(path, f"no 2-D square numeric variable; variables: {_describe(contents)}")
    else:
        raise DataError(
            path, f"several candidate matrices {sorted(candidates)}; pass variable= to choose one"
        )
    if matrix.dtype.kind == "f" and not np.all(np.isfinite(matrix)):
        raise DataError(path, "loop matrix contains NaN or inf")
    return normalise_loop_matrix(matrix)


def _parse_pair(path: Path, line_no: int, fields: list[str], n: int) -> tuple[int, int] | None:
    """(query, match) of one CSV row, or None when it is a header."""
    if len(fields) != 2:
        raise DataError(path, f"expected 2 fields 'query,match', got {len(fields)}", line_no)
    try:
        a, b = int(fields[0]), int(fields[1])
    except ValueError:
        return None
    for value in (a, b):
        if not 0 <= value < n:
            raise DataError(path, f"frame index {value} outside 0..{n - 1}", line_no)
    if a == b:
        raise DataError(path, f"a frame cannot close a loop with itself ({a})", line_no)
    return a, b


def read_loop_pairs(path: str | Path, n: int) -> np.ndarray:
    """Read loop pairs from a CSV file of ``query,match`` lines (header line optional).

    Parameters
    ----------
    path : path
        Text file; blank lines and lines starting with ``#`` are ignored. A pair given with
        ``query < match`` is stored the other way round (the later frame is the query).
    n : int
        Number of frames.

    Returns
    -------
    ndarray, shape (n, n), bool
        ``truth[i, j]`` True only for ``j < i``.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "no such file")
    truth = np.zeros((n, n), dtype=bool)
    seen_data = False
    with path.open(encoding="utf-8", errors="replace") as handle:
        for line_no, line in enumerate(handle, 1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            pair = _parse_pair(path, line_no, [f.strip() for f in text.split(",")], n)
            if pair is None:
                if seen_data:
                    raise DataError(path, f"non-integer frame index in {text!r}", line_no)
                seen_data = True  # the first row may be a header, later rows may not
                continue
            seen_data = True
            truth[max(pair), min(pair)] = True
    return truth


def _check_positions(positions: np.ndarray) -> np.ndarray:
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"positions must have shape (N, 2) or (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions contain NaN or inf")
    return p


def _close_pairs(positions: np.ndarray, radius: float, min_gap: int) -> tuple[np.ndarray, np.ndarray]:
    """(later, earlier) index pairs within ``radius`` and at least ``min_gap`` frames apart."""
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be positive, got {radius}")
    if min_gap < 1:
        raise ValueError(f"min_gap must be >= 1, got {min_gap}")
    pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    earlier, later = pairs[:, 0], pairs[:, 1]  # query_pairs returns i < j
    keep = later - earlier >= min_gap
    return later[keep], earlier[keep]


def loop_truth_from_poses(positions: np.ndarray, radius: float, min_gap: int) -> np.ndarray:
    """Loop truth from positions: frames within ``radius`` of an earlier frame ``min_gap`` back.

    Parameters
    ----------
    positions : ndarray, shape (N, 2) or (N, 3)
        Reference positions [m].
    radius : float
        Largest distance counted as the same place [m] (inclusive).
    min_gap : int
        Smallest index difference ``i - j`` counted as a revisit (excludes the frames just passed).

    Returns
    -------
    ndarray, shape (N, N), bool
        ``truth[i, j]`` True when ``j <= i - min_gap`` and ``||p_i - p_j|| <= radius``.
    """
    p = _check_positions(positions)
    truth = np.zeros((len(p), len(p)), dtype=bool)
    later, earlier = _close_pairs(p, radius, int(min_gap))
    truth[later, earlier] = True
    return truth


def _f1(precision: float, recall: float) -> float:
    return 0.0 if precision + recall == 0 else 2.0 * precision * recall / (precision + recall)


def compare_loop_truth(matrix: np.ndarray, positions: np.ndarray, radius: float, min_gap: int) -> dict:
    """Agreement between a published loop matrix and the truth derived from poses.

    Parameters
    ----------
    matrix : array_like, shape (N, N)
        Published matrix (any orientation; normalised first).
    positions : ndarray, shape (N, 2) or (N, 3)
        Reference positions [m].
    radius : float
        Radius for ``loop_truth_from_poses`` [m].
    min_gap : int
        Minimum index gap for ``loop_truth_from_poses``.

    Returns
    -------
    dict
        ``positives_matrix``, ``positives_poses``, ``both``, ``matrix_only``, ``poses_only``,
        ``query_rows_matrix``, ``query_rows_poses`` (rows with any positive), ``min_gap_matrix``
        (smallest ``i - j`` among the matrix positives), ``matrix_distance_median`` /
        ``_max`` and ``matrix_only_distance_median`` / ``_max`` [m] (NaN when empty), and the
        matrix's ``precision``, ``recall`` and ``f1`` with the pose-derived truth as reference.
    """
    truth = normalise_loop_matrix(matrix)
    p = _check_positions(positions)
    if truth.shape[0] != len(p):
        raise ValueError(f"matrix is {truth.shape[0]}^2 but there are {len(p)} positions")
    derived = loop_truth_from_poses(p, radius, min_gap)
    both = truth & derived
    only = truth & ~derived
    rows, cols = np.nonzero(truth)
    only_rows, only_cols = np.nonzero(only)
    dist = np.linalg.norm(p[rows] - p[cols], axis=1)
    only_dist = np.linalg.norm(p[only_rows] - p[only_cols], axis=1)
    n_matrix, n_poses, n_both = int(truth.sum()), int(derived.sum()), int(both.sum())
    precision = n_both / n_matrix if n_matrix else 0.0
    recall = n_both / n_poses if n_poses else 0.0
    return {
        "radius": float(radius),
        "min_gap": int(min_gap),
        "positives_matrix": n_matrix,
        "positives_poses": n_poses,
        "both": n_both,
        "matrix_only": int(only.sum()),
        "poses_only": int((derived & ~truth).sum()),
        "query_rows_matrix": int(truth.any(axis=1).sum()),
        "query_rows_poses": int(derived.any(axis=1).sum()),
        "min_gap_matrix": int((rows - cols).min()) if len(rows) else 0,
        "matrix_distance_median": float(np.median(dist)) if len(dist) else float("nan"),
        "matrix_distance_max": float(dist.max()) if len(dist) else float("nan"),
        "matrix_only_distance_median": float(np.median(only_dist)) if len(only_dist) else float("nan"),
        "matrix_only_distance_max": float(only_dist.max()) if len(only_dist) else float("nan"),
        "precision": precision,
        "recall": recall,
        "f1": _f1(precision, recall),
    }


def implied_radius(
    matrix: np.ndarray, positions: np.ndarray, min_gap: int, radii: np.ndarray | None = None
) -> tuple[float, float]:
    """The radius whose pose-derived truth best matches a published matrix (highest F1).

    Parameters
    ----------
    matrix : array_like, shape (N, N)
        Published matrix (any orientation).
    positions : ndarray, shape (N, 2) or (N, 3)
        Reference positions [m].
    min_gap : int
        Minimum index gap of the derived truth.
    radii : ndarray, optional
        Candidate radii [m]; default 0.5 m steps from 0.5 to 30 m.

    Returns
    -------
    radius : float
        Best candidate [m].
    f1 : float
        Its F1 score.
    """
    truth = normalise_loop_matrix(matrix)
    p = _check_positions(positions)
    radii = np.arange(0.5, 30.01, 0.5) if radii is None else np.sort(np.asarray(radii, dtype=np.float64))
    later, earlier = _close_pairs(p, float(radii[-1]), int(min_gap))
    dist = np.linalg.norm(p[later] - p[earlier], axis=1)
    in_matrix = truth[later, earlier]
    n_matrix = int(truth.sum())
    best = (float(radii[0]), -1.0)
    for radius in radii:
        inside = dist <= radius
        n_both, n_poses = int((inside & in_matrix).sum()), int(inside.sum())
        precision = n_both / n_matrix if n_matrix else 0.0
        recall = n_both / n_poses if n_poses else 0.0
        score = _f1(precision, recall)
        if score > best[1]:
            best = (float(radius), score)
    return best
