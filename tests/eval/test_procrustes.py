"""Procrustes shape difference equals scipy.spatial.procrustes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import procrustes as scipy_procrustes

from loopgraph.eval.procrustes import procrustes, shape_difference, trajectory_shape_difference
from loopgraph.frontend.geometry import se3
from loopgraph.frontend.types import Trajectory


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), n=st.integers(3, 30))
def test_equals_scipy(seed, d, n):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, d))
    b = rng.uniform(0.5, 3) * a @ np.linalg.qr(rng.normal(size=(d, d)))[0] + rng.normal(
        scale=0.3, size=(n, d)
    )
    m1, m2, disparity = scipy_procrustes(a, b)
    r = procrustes(a, b)
    assert r.mu == pytest.approx(disparity, abs=1e-12)
    np.testing.assert_allclose(r.reference, m1, atol=1e-12)
    np.testing.assert_allclose(r.aligned, m2, atol=1e-12)


def test_same_shape_is_zero_and_reflection_option():
    a = np.array([[0.0, 0], [1, 0], [1, 2], [0, 3]])
    assert shape_difference(a, 2 * a + 5) == pytest.approx(0, abs=1e-15)
    mirrored = a * [1, -1]
    assert shape_difference(a, mirrored) == pytest.approx(0, abs=1e-15)
    assert shape_difference(a, mirrored, allow_reflection=False) > 0.01


def test_trajectory_shape_difference_and_errors():
    pos = np.c_[np.cos(np.linspace(0, 3, 20)), np.sin(np.linspace(0, 3, 20)), np.zeros(20)]
    t = Trajectory(np.arange(20.0), se3(np.tile(np.eye(3), (20, 1, 1)), pos))
    assert trajectory_shape_difference(t, t) == pytest.approx(0, abs=1e-15)
    with pytest.raises(ValueError, match="coincide"):
        shape_difference(np.zeros((4, 2)), np.ones((4, 2)))
