"""A method's score mapped to a belief ``P(correct | score)``, fitted on labelled hypotheses.

Calibration is what lets several loop-closure methods be fused without hand-tuned weights: each
method's score means something different (``fs``: a cosine similarity crowded at 0.95-0.99;
``sphere-tsidf``: integrated posterior mass times an inlier ratio; ``laser-bayes``: a node
posterior), and the fusion needs, for every source, a belief in ``H`` and how much the source
knows at all (its ignorance, the mass it leaves on ``Theta``).

- **Belief**: isotonic regression (pool-adjacent-violators) of the 0/1 label on the score, each
  block's rate by Laplace's rule of succession, after pooling the scores into at most ``bins``
  quantile bins, so the stored table is a few
  knots ``(score, belief)`` read back by linear interpolation (clamped at both ends). Isotonic,
  not logistic: the scores of these methods are not a logistic function of anything (``fs``'s
  correct and wrong loops overlap just below 1), and monotonicity is all one may assume.
- **Ignorance**: ``1 - Gini = 2 (1 - AUC)``, clipped to [0, 1], where AUC is the ROC area of the
  calibrated beliefs separating correct from wrong hypotheses on the training data: a source that ranks
  correct hypotheses above wrong ones perfectly (AUC 1) knows everything it says, one that ranks
  at chance (AUC 0.5) knows nothing.

Two variants per method. ``images``: every training hypothesis, for runs whose frames carry no
odometry. ``odometry``: only the training hypotheses the odometry source does not contradict
(its ``m(notH)`` below one half, ``frontend.evidence.odometry`` with the DS filter's drift
allowance), i.e. ``P(correct | score, odometry consistent)``: the odometry source puts mass on
``notH`` only and can never raise a belief, so where it runs alongside, the image evidence of the
hypotheses it leaves standing is worth what it is among those. On the synthetic world the two
differ because of the twin places: exact copies of each other, which images cannot tell apart
and odometry can (15-28 m apart).

The shipped table (``calibration.toml`` beside this module) is written by
``scripts/calibrate_methods.py`` from the synthetic world's seeds 10-12, never from a sequence a
benchmark scores.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.stats import rankdata

__all__ = [
    "Calibration",
    "CALIBRATION_FILE",
    "VARIANTS",
    "Knots",
    "fit_knots",
    "isotonic_knots",
    "roc_auc",
    "fit_calibration",
    "load_calibrations",
    "calibration_for",
]

CALIBRATION_FILE = Path(__file__).with_name("calibration.toml")
VARIANTS = ("odometry", "images")


@dataclass(frozen=True)
class Knots:
    """A non-decreasing map from scores to beliefs, read by linear interpolation (clamped).

    Attributes
    ----------
    scores, beliefs : tuple of float
        ``scores`` strictly increasing, ``beliefs`` non-decreasing in [0, 1].
    samples, positives : int
        Training hypotheses behind the knots and how many were correct (for the record).
    """

    scores: tuple[float, ...]
    beliefs: tuple[float, ...]
    samples: int = 0
    positives: int = 0

    def __post_init__(self) -> None:
        s, b = np.asarray(self.scores, dtype=np.float64), np.asarray(self.beliefs, dtype=np.float64)
        if s.ndim != 1 or s.shape != b.shape or len(s) == 0:
            raise ValueError("calibration needs equal-length, non-empty score and belief knots")
        if np.any(np.diff(s) <= 0) or np.any(np.diff(b) < 0):
            raise ValueError("calibration knots must have increasing scores and non-decreasing beliefs")
        if np.any((b < 0) | (b > 1)):
            raise ValueError("calibration beliefs must lie in [0, 1]")
        object.__setattr__(self, "scores", tuple(float(v) for v in s))
        object.__setattr__(self, "beliefs", tuple(float(v) for v in b))

    def __call__(self, scores: np.ndarray | float) -> np.ndarray:
        """Belief of each score, same shape, in [0, 1]."""
        return np.interp(np.asarray(scores, dtype=np.float64), self.scores, self.beliefs)


@dataclass(frozen=True)
class Calibration:
    """How one method's hypotheses become beliefs.

    A method's own decision is information too: the hypotheses it accepted and its other
    candidates get their own knots (``fs`` accepts at 0.985, ``laser-bayes`` only after ICP).

    Attributes
    ----------
    accepted, candidate : Knots
        The maps of the method's accepted hypotheses and of its other best candidates.
    ignorance : float in [0, 1]
        The method's measured ignorance, ``2 (1 - AUC)`` of its calibrated beliefs, clipped.
    auc : float
        That ROC AUC on the training data (for the record).
    """

    accepted: Knots
    candidate: Knots
    ignorance: float
    auc: float = float("nan")

    def __post_init__(self) -> None:
        if not 0.0 <= self.ignorance <= 1.0:
            raise ValueError(f"calibration ignorance must lie in [0, 1], got {self.ignorance}")

    def belief(self, scores: np.ndarray, accepted: np.ndarray) -> np.ndarray:
        """Belief of each hypothesis, shape (K,), from its score and whether the method accepted it."""
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        return np.where(np.asarray(accepted, dtype=bool), self.accepted(scores), self.candidate(scores))


def _rate(block: list[float]) -> float:
    """Laplace's rule of succession over a block ``[sum of scores, correct, count]``."""
    return (block[1] + 1.0) / (block[2] + 2.0)


def isotonic_knots(scores: np.ndarray, labels: np.ndarray, bins: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Knots of the isotonic (non-decreasing) regression of ``labels`` on ``scores``.

    Parameters
    ----------
    scores : ndarray, shape (K,)
    labels : ndarray, shape (K,), bool or 0/1
    bins : int
        The scores are first pooled into at most this many quantile bins (equal scores stay in
        one bin), each a weighted point at its mean score; PAV then merges violating bins.

    Returns
    -------
    knot_scores : ndarray, shape (B,), strictly increasing
        Mean score of each pooled block.
    knot_beliefs : ndarray, shape (B,), non-decreasing, in (0, 1)
        Each block's rate of correct labels by Laplace's rule of succession, ``(k + 1) / (n + 2)``:
        a block of 3 correct of 3 gives 0.8, not a dogmatic 1 that no other source could
        contradict in Dempster's rule (the PAV merges compare these rates too).
    """
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    y = np.asarray(labels, dtype=np.float64).reshape(-1)
    if s.shape != y.shape or not len(s):
        raise ValueError(f"scores and labels must be non-empty and of one length, got {s.shape}, {y.shape}")
    order = np.argsort(s, kind="stable")
    s, y = s[order], y[order]
    edges = np.unique(np.quantile(s, np.linspace(0, 1, bins + 1)[1:-1]))
    bin_of = np.searchsorted(edges, s, side="right")
    # blocks: [sum of scores, sum of labels, count], merged while a later block's mean is lower
    blocks: list[list[float]] = []
    for b in np.unique(bin_of):
        member = bin_of == b
        blocks.append([float(s[member].sum()), float(y[member].sum()), float(member.sum())])
        while len(blocks) > 1 and _rate(blocks[-2]) >= _rate(blocks[-1]):
            last = blocks.pop()
            blocks[-1] = [a + c for a, c in zip(blocks[-1], last, strict=True)]
    arr = np.array(blocks)
    knot_scores, knot_beliefs = arr[:, 0] / arr[:, 2], (arr[:, 1] + 1.0) / (arr[:, 2] + 2.0)
    if len(knot_scores) == 1:  # one block: a flat map, given two knots so that it spans the scores
        knot_scores = np.array([s[0], max(s[-1], s[0] + 1e-9)])
        knot_beliefs = np.repeat(knot_beliefs, 2)
    return knot_scores, knot_beliefs


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """ROC area of ``scores`` separating ``labels`` True from False (ties count half); NaN if one class."""
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    y = np.asarray(labels, dtype=bool).reshape(-1)
    pos, neg = int(y.sum()), int((~y).sum())
    if pos == 0 or neg == 0:
        return float("nan")
    ranks = rankdata(s)
    return float((ranks[y].sum() - pos * (pos + 1) / 2) / (pos * neg))


def fit_knots(scores: np.ndarray, labels: np.ndarray, bins: int = 24) -> Knots:
    """Isotonic knots of labelled scores; no samples: a flat map at belief 0."""
    labels = np.asarray(labels, dtype=bool).reshape(-1)
    if not labels.size:
        return Knots((0.0, 1.0), (0.0, 0.0))
    knot_scores, knot_beliefs = isotonic_knots(scores, labels, bins)
    return Knots(tuple(knot_scores), tuple(knot_beliefs), int(labels.size), int(labels.sum()))


def fit_calibration(
    scores: np.ndarray, accepted: np.ndarray, labels: np.ndarray, bins: int = 24
) -> Calibration:
    """Knots for the accepted and the other hypotheses, and the measured ignorance (module docstring).

    Parameters
    ----------
    scores : ndarray, shape (K,)
        The method's scores of its training hypotheses.
    accepted : ndarray, shape (K,), bool
        Whether the method accepted each.
    labels : ndarray, shape (K,), bool
        Whether each is a true loop.
    """
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    accepted = np.asarray(accepted, dtype=bool).reshape(-1)
    labels = np.asarray(labels, dtype=bool).reshape(-1)
    calibration = Calibration(
        fit_knots(scores[accepted], labels[accepted], bins),
        fit_knots(scores[~accepted], labels[~accepted], bins),
        1.0,
    )
    auc = roc_auc(calibration.belief(scores, accepted), labels)
    ignorance = 1.0 if not np.isfinite(auc) else float(np.clip(2.0 * (1.0 - auc), 0.0, 1.0))
    return dataclasses.replace(calibration, ignorance=ignorance, auc=auc)


def _knots(table: dict) -> Knots:
    return Knots(
        tuple(table["scores"]),
        tuple(table["beliefs"]),
        int(table.get("samples", 0)),
        int(table.get("positives", 0)),
    )


@cache
def _read(path: str) -> dict[tuple[str, str], Calibration]:
    from loopgraph.frontend.errors import DataError

    try:
        with open(path, "rb") as handle:
            tables = tomllib.load(handle)
    except FileNotFoundError:
        raise DataError(path, "calibration file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise DataError(path, f"not valid TOML: {exc}") from None
    out = {}
    for name, variants in tables.items():
        for variant, table in variants.items():
            if variant == "training":  # the datasets it was fitted on, for the record
                continue
            try:
                if variant not in VARIANTS:
                    raise ValueError(f"unknown variant (allowed: {', '.join(VARIANTS)})")
                out[name, variant] = Calibration(
                    _knots(table["accepted"]), _knots(table["candidate"]), float(table["ignorance"]),
                    float(table.get("auc", "nan")),
                )  # fmt: skip
            except (KeyError, TypeError, ValueError, AttributeError) as exc:
                raise DataError(path, f"[{name}.{variant}]: {exc}") from None
    return out


def load_calibrations(path: str | Path | None = None) -> dict[tuple[str, str], Calibration]:
    """Every ``(method, variant)`` calibration of a TOML file (``[METHOD.VARIANT]`` tables).

    Default: the shipped file, ``CALIBRATION_FILE``.
    """
    return _read(str(Path(path) if path else CALIBRATION_FILE))


def calibration_for(method: str, variant: str, path: str | Path | None = None) -> Calibration:
    """The calibration of ``method`` for ``variant`` (``VARIANTS``); ``DataError`` naming the file if none."""
    from loopgraph.frontend.errors import DataError

    tables = load_calibrations(path)
    if (method, variant) not in tables:
        file = str(Path(path) if path else CALIBRATION_FILE)
        have = ", ".join(sorted(f"{m}.{v}" for m, v in tables))
        raise DataError(file, f"no calibration for method {method!r}, {variant} (has: {have})")
    return tables[method, variant]
