"""Dempster-Shafer mass functions over a finite frame of discernment (Goedemé et al., seed 000, eqs. 1-3).

A mass function (basic probability assignment) gives each subset ``A`` of the frame ``Theta`` a
mass ``m(A) >= 0`` with ``m(empty) = 0`` and masses summing to 1 (eq. 1). The mass on ``Theta``
itself is the *ignorance*. Two sources are fused by Dempster's rule (eq. 2), which drops the mass
of contradictory products (the conflict ``K``) and renormalises by ``1 - K``; with ``K = 1`` the
sources contradict each other completely and the rule is undefined (``TotalConflictError``).
Yager's rule instead moves the conflict mass to ``Theta`` (it turns into ignorance), so it is
always defined and never renormalises. Support (belief) and plausibility bound the probability of
a set from below and above (eq. 3).

Pure Python and numbers only: no images, no numpy arrays. Elements of the frame are strings;
subsets are ``frozenset`` of them. ``binary_mass`` builds the masses of one loop hypothesis over
``{H, notH}`` as the paper's eq. 7 does.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

__all__ = [
    "H",
    "NOT_H",
    "HYPOTHESIS_FRAME",
    "TOLERANCE",
    "MassFunction",
    "TotalConflictError",
    "mass_function",
    "vacuous",
    "binary_mass",
    "conflict",
    "combine_dempster",
    "combine_yager",
    "combine_all",
    "support",
    "plausibility",
]

H = "H"
NOT_H = "notH"
HYPOTHESIS_FRAME = frozenset({H, NOT_H})
TOLERANCE = 1e-9  # masses summing to 1 within this are accepted (floating-point sums)


class TotalConflictError(ValueError):
    """Dempster's rule met total conflict (``K = 1``): the sources share no possible outcome."""


@dataclass(frozen=True)
class MassFunction:
    """A basic probability assignment over ``frame``.

    Attributes
    ----------
    frame : frozenset of str
        The frame of discernment ``Theta`` (mutually exclusive outcomes), non-empty.
    masses : mapping of frozenset of str to float
        The focal elements (subsets with non-zero mass) and their masses; read-only.
    """

    frame: frozenset
    masses: Mapping[frozenset, float]

    def __post_init__(self) -> None:
        if not self.frame:
            raise ValueError("the frame of discernment must not be empty")
        clean: dict[frozenset, float] = {}
        for subset, value in self.masses.items():
            subset = frozenset(subset)
            value = float(value)
            if not subset <= self.frame:
                raise ValueError(f"focal element {sorted(subset)} is not a subset of {sorted(self.frame)}")
            if not (value >= -TOLERANCE and value <= 1 + TOLERANCE):  # also rejects NaN
                raise ValueError(f"mass of {sorted(subset)} must be in [0, 1], got {value}")
            if not subset and value > TOLERANCE:
                raise ValueError(f"the empty set must have mass 0 (eq. 1), got {value}")
            if subset and value > 0:
                clean[subset] = clean.get(subset, 0.0) + min(value, 1.0)
        total = sum(clean.values())
        if abs(total - 1.0) > TOLERANCE:
            raise ValueError(f"masses must sum to 1 (eq. 1), got {total!r}")
        object.__setattr__(self, "frame", frozenset(self.frame))
        object.__setattr__(self, "masses", MappingProxyType(clean))

    def __getitem__(self, subset: Iterable[str]) -> float:
        """Mass of ``subset`` (0 when it is not a focal element)."""
        return self.masses.get(frozenset(subset), 0.0)

    @property
    def ignorance(self) -> float:
        """Mass on the whole frame, ``m(Theta)``."""
        return self[self.frame]


def mass_function(frame: Iterable[str], masses: Mapping[Iterable[str], float]) -> MassFunction:
    """A ``MassFunction`` from plain iterables (``{("H",): 0.6, ("H", "notH"): 0.4}``)."""
    return MassFunction(frozenset(frame), {frozenset(k): v for k, v in masses.items()})


def vacuous(frame: Iterable[str]) -> MassFunction:
    """Total ignorance, ``m(Theta) = 1``: the identity of both combination rules."""
    frame = frozenset(frame)
    return MassFunction(frame, {frame: 1.0})


def binary_mass(similarity: float, certainty: float) -> MassFunction:
    """Masses of one loop hypothesis over ``{H, notH}`` (eq. 7).

    ``m(H) = s xi``, ``m(notH) = (1 - s) xi``, ``m(Theta) = 1 - xi``.

    Parameters
    ----------
    similarity : float in [0, 1]
        ``s``: how much the source's evidence says "same place".
    certainty : float in [0, 1]
        ``xi``: how much the source knows; ``1 - xi`` is its ignorance (eq. 5's function gives it
        for a neighbouring hypothesis; a hypothesis's own masses use ``1 - initial ignorance``).
    """
    if not (0.0 <= similarity <= 1.0 and 0.0 <= certainty <= 1.0):
        raise ValueError(f"similarity and certainty must be in [0, 1], got {similarity}, {certainty}")
    masses = {frozenset({H}): similarity * certainty, frozenset({NOT_H}): (1.0 - similarity) * certainty,
              HYPOTHESIS_FRAME: 1.0 - certainty}  # fmt: skip
    return MassFunction(HYPOTHESIS_FRAME, masses)


def _products(m1: MassFunction, m2: MassFunction) -> tuple[dict[frozenset, float], float]:
    """Unnormalised conjunctive combination: mass per non-empty intersection, and the conflict K."""
    if m1.frame != m2.frame:
        raise ValueError(f"mass functions over different frames: {sorted(m1.frame)} vs {sorted(m2.frame)}")
    joint: dict[frozenset, float] = {}
    k = 0.0
    for a, ma in m1.masses.items():
        for b, mb in m2.masses.items():
            c = a & b
            if c:
                joint[c] = joint.get(c, 0.0) + ma * mb
            else:
                k += ma * mb
    return joint, k


def conflict(m1: MassFunction, m2: MassFunction) -> float:
    """The conflict ``K = sum_{A & B = empty} m1(A) m2(B)`` of two sources, in [0, 1]."""
    return _products(m1, m2)[1]


def combine_dempster(m1: MassFunction, m2: MassFunction) -> tuple[MassFunction, float]:
    """Dempster's rule of combination (eq. 2) and the conflict it normalised away.

    Returns
    -------
    MassFunction
        ``m1 (+) m2``.
    float
        The conflict ``K`` in [0, 1): the mass of the empty intersections before renormalising.

    Raises
    ------
    TotalConflictError
        ``K = 1`` (within ``TOLERANCE``): no outcome is possible for both sources.
    """
    joint, k = _products(m1, m2)
    remaining = sum(joint.values())  # = 1 - K, summed directly to keep the small terms exact
    if remaining <= TOLERANCE:
        raise TotalConflictError(f"total conflict (K = {k:.12g}): Dempster's rule is undefined")
    return MassFunction(m1.frame, {c: v / remaining for c, v in joint.items()}), k


def combine_yager(m1: MassFunction, m2: MassFunction) -> tuple[MassFunction, float]:
    """Yager's rule: the conjunctive products, with the conflict ``K`` added to ``m(Theta)``.

    Never renormalises, so it is defined for any two sources (total conflict becomes total
    ignorance). Commutative, with the vacuous mass as identity, but not associative.

    Returns
    -------
    MassFunction
    float
        The conflict ``K`` in [0, 1] that became ignorance.
    """
    joint, k = _products(m1, m2)
    joint[m1.frame] = joint.get(m1.frame, 0.0) + k
    total = sum(joint.values())  # 1 up to rounding; divide so that eq. 1 holds exactly as checked
    return MassFunction(m1.frame, {c: v / total for c, v in joint.items()}), k


def combine_all(masses: Iterable[MassFunction], rule: str = "dempster") -> tuple[MassFunction, list[float]]:
    """Fold ``masses`` left to right with ``rule`` (``"dempster"`` or ``"yager"``).

    Returns the combined mass function and the conflict of each step, ``len(masses) - 1`` values.
    ``ValueError`` for an empty input or an unknown rule.
    """
    rules = {"dempster": combine_dempster, "yager": combine_yager}
    if rule not in rules:
        raise ValueError(f"unknown combination rule {rule!r}; use one of {', '.join(rules)}")
    items = list(masses)
    if not items:
        raise ValueError("nothing to combine")
    combined, conflicts = items[0], []
    for other in items[1:]:
        combined, k = rules[rule](combined, other)
        conflicts.append(k)
    return combined, conflicts


def support(m: MassFunction, subset: Iterable[str]) -> float:
    """Support (belief) of ``subset``: the mass of every focal element inside it (eq. 3)."""
    a = frozenset(subset)
    return sum(v for b, v in m.masses.items() if b <= a)


def plausibility(m: MassFunction, subset: Iterable[str]) -> float:
    """Plausibility of ``subset``: the mass of every focal element meeting it (eq. 3)."""
    a = frozenset(subset)
    return sum(v for b, v in m.masses.items() if b & a)
