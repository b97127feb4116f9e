"""Loop candidates for ``loopgraph optimize --candidates``: a CSV read into ``Constraint``s.

Two layouts, told by the first line:

- **g2o fields**, one candidate per line: the numeric fields of a g2o edge line after its tag
  (vertex ids, relative pose, upper triangle of the information in g2o order), optionally
  followed by a belief in [0, 1]::

      i,j,dx,dy,dtheta,I11,I12,I13,I22,I23,I33[,belief]               (2D)
      i,j,x,y,z,qx,qy,qz,qw,<21 information values>[,belief]           (3D)

  A first line that does not start with a number is a header; ``#`` lines are comments.
- **a run's ``loops.csv``** (``eval.outputs.write_loops_csv``; header ``query,match,score,...``
  with a ``measurement`` column): each row is the loop ``match -> query`` with that measurement
  (the same g2o fields, space-separated) and its ``score`` as the belief. So every candidate a
  run's back end saw, rejected ones included, can be solved again on the run's ``graph.g2o``.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from loopgraph.backend.g2o import information_from_upper
from loopgraph.backend.pose_graph import Constraint
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import quat_to_rotation, se2, se3

__all__ = ["read_candidates", "vertex_ids"]


def vertex_ids(path: Path) -> np.ndarray:
    """Sorted vertex ids of a g2o file, shape (N,): node k of ``read_g2o`` is vertex ``ids[k]``.

    A file without vertex lines numbers its nodes by the ids its edges name (as ``read_g2o``).
    """
    lines = path.read_text(encoding="utf-8").splitlines()
    ids = [int(line.split()[1]) for line in lines if line.startswith("VERTEX_")]
    if not ids:
        ids = list({int(v) for line in lines if line.startswith("EDGE_") for v in line.split()[1:3]})
    return np.array(sorted(ids), dtype=int)


def _candidate(values: np.ndarray, dim: int, index: dict[int, int], path: Path, line: int):
    n_pose, n_info = (3, 6) if dim == 3 else (7, 21)
    if len(values) not in (2 + n_pose + n_info, 3 + n_pose + n_info):
        raise DataError(
            path, f"expected {2 + n_pose + n_info} or {3 + n_pose + n_info} fields, got {len(values)}", line
        )
    ids = (int(values[0]), int(values[1]))
    if any(v not in index for v in ids) or ids[0] == ids[1]:
        raise DataError(path, f"candidate {ids[0]}-{ids[1]} refers to an unknown vertex or to itself", line)
    pose = values[2 : 2 + n_pose]
    info = information_from_upper(values[2 + n_pose : 2 + n_pose + n_info], dim, translation_first=dim == 6)
    T = se2(*pose) if dim == 3 else se3(quat_to_rotation(pose[3:]), pose[:3])
    belief = float(values[2 + n_pose + n_info]) if len(values) > 2 + n_pose + n_info else 1.0
    try:
        return Constraint(index[ids[0]], index[ids[1]], T, info, "loop", "candidates", belief)
    except ValueError as exc:
        raise DataError(path, str(exc), line) from None


def read_candidates(path: Path, ids: np.ndarray, dim: int) -> list:
    """Loop candidates of a CSV file as ``Constraint``s on node indices (see the module docstring).

    Parameters
    ----------
    path : Path
        The CSV file.
    ids : ndarray, shape (N,)
        Sorted vertex ids of the graph (``vertex_ids``).
    dim : int
        Tangent dimension of the graph: 3 (SE(2)) or 6 (SE(3)).
    """
    index = {int(v): k for k, v in enumerate(ids)}
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(path, f"cannot read candidates: {exc}") from None
    first = text.lstrip().split("\n", 1)[0]
    if "query" in first and "measurement" in first:
        return _loops_csv_candidates(path, text, index, dim)
    constraints = []
    for number, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        fields = [f.strip() for f in row if f.strip()]
        if not fields or fields[0].startswith("#"):
            continue
        try:
            values = np.array([float(f) for f in fields])
        except ValueError:
            if not constraints and number == 1:
                continue  # header
            raise DataError(path, f"not a number in {','.join(fields)!r}", number) from None
        if not np.all(np.isfinite(values)):
            raise DataError(path, "NaN or infinite value", number)
        constraints.append(_candidate(values, dim, index, path, number))
    return constraints


def _loops_csv_candidates(path: Path, text: str, index: dict[int, int], dim: int) -> list[Constraint]:
    rows = csv.DictReader(io.StringIO(text))
    missing = {"query", "match", "score", "measurement"} - set(rows.fieldnames or ())
    if missing:
        raise DataError(path, f"loops.csv header lacks {', '.join(sorted(missing))}", 1)
    constraints = []
    for number, row in enumerate(rows, start=2):
        try:
            fields = [float(row["match"]), float(row["query"])]
            fields += [float(v) for v in row["measurement"].split()]
            fields.append(float(row["score"]))
        except (TypeError, ValueError):
            raise DataError(path, "query, match, score and measurement must be numbers", number) from None
        values = np.array(fields)
        if not np.all(np.isfinite(values)):
            raise DataError(path, "NaN or infinite value", number)
        constraints.append(_candidate(values, dim, index, path, number))
    return constraints
