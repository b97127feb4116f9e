"""Dempster-Shafer mass functions: eqs. 1-3 of Goedemé et al. and Yager's rule, on real numbers."""

import itertools

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from loopgraph.frontend.evidence.dempster_shafer import (
    HYPOTHESIS_FRAME,
    NOT_H,
    H,
    TotalConflictError,
    binary_mass,
    combine_all,
    combine_dempster,
    combine_yager,
    conflict,
    mass_function,
    plausibility,
    support,
    vacuous,
)

FRAME = frozenset("abc")
SUBSETS = [frozenset(s) for r in (1, 2, 3) for s in itertools.combinations(sorted(FRAME), r)]


@st.composite
def masses(draw):
    """A random mass function over {a, b, c}: random focal elements, random weights."""
    weights = draw(st.lists(st.floats(0.0, 1.0), min_size=len(SUBSETS), max_size=len(SUBSETS)))
    assume(sum(weights) > 1e-3)
    total = sum(weights)
    return mass_function(FRAME, {s: w / total for s, w in zip(SUBSETS, weights, strict=True)})


def _close(m1, m2, tol=1e-9):
    return all(abs(m1[s] - m2[s]) <= tol for s in SUBSETS)


def test_worked_example_two_sources():
    # m1: H 0.6, Theta 0.4; m2: notH 0.5, Theta 0.5 -> K = 0.3, then renormalised by 0.7
    m1 = binary_mass(1.0, 0.6)
    m2 = binary_mass(0.0, 0.5)
    combined, k = combine_dempster(m1, m2)
    assert k == pytest.approx(0.3)
    assert combined[{H}] == pytest.approx(0.3 / 0.7)
    assert combined[{NOT_H}] == pytest.approx(0.2 / 0.7)
    assert combined[HYPOTHESIS_FRAME] == pytest.approx(0.2 / 0.7)
    assert support(combined, {H}) == pytest.approx(0.3 / 0.7)
    assert plausibility(combined, {H}) == pytest.approx(0.5 / 0.7)
    yager, k_y = combine_yager(m1, m2)
    assert k_y == pytest.approx(0.3)
    assert yager[{H}] == pytest.approx(0.3) and yager[HYPOTHESIS_FRAME] == pytest.approx(0.5)


def test_binary_mass_is_eq_7():
    m = binary_mass(0.8, 0.75)
    assert m[{H}] == pytest.approx(0.6) and m[{NOT_H}] == pytest.approx(0.15)
    assert m.ignorance == pytest.approx(0.25)


def test_invalid_masses_are_errors():
    with pytest.raises(ValueError, match="sum to 1"):
        mass_function(FRAME, {"a": 0.5})
    with pytest.raises(ValueError, match="not a subset"):
        mass_function(FRAME, {"d": 1.0})
    with pytest.raises(ValueError, match="empty set"):
        mass_function(FRAME, {(): 0.5, "a": 0.5})
    with pytest.raises(ValueError, match="different frames"):
        combine_dempster(vacuous("ab"), vacuous("abc"))
    with pytest.raises(ValueError, match="unknown combination rule"):
        combine_all([vacuous("ab")], "mean")


def test_total_conflict_is_a_clear_error_and_yager_turns_it_into_ignorance():
    certain_h, certain_not = binary_mass(1.0, 1.0), binary_mass(0.0, 1.0)
    assert conflict(certain_h, certain_not) == 1.0
    with pytest.raises(TotalConflictError, match="total conflict"):
        combine_dempster(certain_h, certain_not)
    yager, k = combine_yager(certain_h, certain_not)
    assert k == 1.0 and yager.ignorance == 1.0


@settings(max_examples=200, deadline=None)
@given(masses(), masses())
def test_dempster_is_commutative(m1, m2):
    assume(conflict(m1, m2) < 1 - 1e-6)
    a, ka = combine_dempster(m1, m2)
    b, kb = combine_dempster(m2, m1)
    assert _close(a, b) and ka == pytest.approx(kb, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(masses(), masses(), masses())
def test_dempster_is_associative(m1, m2, m3):
    try:
        left = combine_dempster(combine_dempster(m1, m2)[0], m3)[0]
        right = combine_dempster(m1, combine_dempster(m2, m3)[0])[0]
    except TotalConflictError:
        assume(False)
    # renormalising by a small 1 - K magnifies rounding; compare relative to that
    assert _close(left, right, tol=1e-6)


@settings(max_examples=200, deadline=None)
@given(masses())
def test_vacuous_mass_is_the_identity(m):
    for rule in (combine_dempster, combine_yager):
        combined, k = rule(m, vacuous(FRAME))
        assert k == 0.0 and _close(combined, m)


@settings(max_examples=200, deadline=None)
@given(masses(), masses())
def test_yager_keeps_total_mass_one_and_never_raises(m1, m2):
    combined, k = combine_yager(m1, m2)
    assert sum(combined.masses.values()) == pytest.approx(1.0, abs=1e-12)
    assert 0.0 <= k <= 1.0 + 1e-12
    assert combined.ignorance >= m1.ignorance * m2.ignorance + k - 1e-9
    b, _ = combine_yager(m2, m1)
    assert _close(combined, b)


@settings(max_examples=200, deadline=None)
@given(masses(), st.sampled_from(SUBSETS))
def test_support_never_exceeds_plausibility(m, subset):
    spt, pls = support(m, subset), plausibility(m, subset)
    assert -1e-12 <= spt <= pls + 1e-12 <= 1 + 2e-12
    # duality: Pls(A) = 1 - Spt(not A)
    assert pls == pytest.approx(1.0 - support(m, FRAME - subset), abs=1e-9)


def test_combine_all_reports_each_step_conflict():
    sources = [binary_mass(0.9, 0.5), binary_mass(0.2, 0.5), binary_mass(0.9, 0.5)]
    combined, conflicts = combine_all(sources)
    assert len(conflicts) == 2 and all(0 < k < 1 for k in conflicts)
    assert support(combined, {H}) > sources[0][{H}]  # two of three agree on H
