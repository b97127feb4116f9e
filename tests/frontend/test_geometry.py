"""Group laws and log/exp round trips of the SE(2)/SE(3) helpers (property tests)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from loopgraph.frontend import geometry as g

finite = st.floats(-50.0, 50.0, allow_nan=False)
angle = st.floats(-np.pi + 1e-6, np.pi - 1e-6, allow_nan=False)
# Each component below 1.8 rad keeps the rotation angle under pi, where log is the inverse of exp.
small_angle_vec = st.tuples(*(st.floats(-1.8, 1.8, allow_nan=False),) * 3)


@st.composite
def se2_pose(draw):
    return g.se2(draw(finite), draw(finite), draw(angle))


@st.composite
def se3_pose(draw):
    w = np.array(draw(small_angle_vec))
    t = np.array([draw(finite) for _ in range(3)])
    return g.se3(g.so3_exp(w), t)


@settings(max_examples=200, deadline=None)
@given(se2_pose(), se2_pose(), se2_pose())
def test_se2_group_laws(a, b, c):
    np.testing.assert_allclose((a @ b) @ c, a @ (b @ c), atol=1e-9)
    np.testing.assert_allclose(a @ g.se2_inverse(a), np.eye(3), atol=1e-9)
    np.testing.assert_allclose(g.se2_inverse(a @ b), g.se2_inverse(b) @ g.se2_inverse(a), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(se2_pose())
def test_se2_log_exp_round_trip(T):
    np.testing.assert_allclose(g.se2_exp(g.se2_log(T)), T, atol=1e-8)
    np.testing.assert_allclose(g.se2(*g.se2_params(T)), T, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.tuples(finite, finite, angle))
def test_se2_exp_log_round_trip(xi):
    xi = np.array(xi)
    np.testing.assert_allclose(g.se2_log(g.se2_exp(xi)), xi, atol=1e-7)


def test_se2_exp_pure_rotation_and_translation():
    np.testing.assert_allclose(g.se2_exp([1.0, 2.0, 0.0]), g.se2(1.0, 2.0, 0.0), atol=1e-15)
    # Quarter turn with unit forward velocity ends on the arc of radius 2/pi.
    T = g.se2_exp([1.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(g.se2_params(T), [2 / np.pi, 2 / np.pi, np.pi / 2], atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(se3_pose(), se3_pose(), se3_pose())
def test_se3_group_laws(a, b, c):
    np.testing.assert_allclose((a @ b) @ c, a @ (b @ c), atol=1e-8)
    np.testing.assert_allclose(a @ g.se3_inverse(a), np.eye(4), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(se3_pose())
def test_se3_log_exp_round_trip(T):
    np.testing.assert_allclose(g.se3_exp(g.se3_log(T)), T, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(small_angle_vec, st.tuples(finite, finite, finite))
def test_se3_exp_log_round_trip(w, t):
    xi = np.array([*w, *t])
    np.testing.assert_allclose(g.se3_log(g.se3_exp(xi)), xi, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(se3_pose())
def test_quaternion_round_trip(T):
    R = T[:3, :3]
    q = g.rotation_to_quat(R)
    assert q[3] >= 0
    np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-12)
    np.testing.assert_allclose(g.quat_to_rotation(q), R, atol=1e-9)


def test_so3_log_near_pi():
    w = np.array([0.0, 0.0, np.pi - 1e-9])
    np.testing.assert_allclose(np.abs(g.so3_log(g.so3_exp(w))), np.abs(w), atol=1e-6)


def test_stacks_and_lifting():
    rng = np.random.default_rng(0)
    params = rng.normal(size=(10, 3))
    T2 = g.se2(*params.T)
    assert T2.shape == (10, 3, 3)
    T3 = g.se2_to_se3(T2)
    np.testing.assert_allclose(g.se3_to_se2(T3), T2, atol=1e-12)
    np.testing.assert_allclose(g.relative(T2[:-1], T2[1:]), g.se2_inverse(T2[:-1]) @ T2[1:], atol=1e-12)
    np.testing.assert_allclose(g.wrap_angle([np.pi, -np.pi, 3 * np.pi]), [-np.pi] * 3, atol=1e-12)


def test_quaternion_scale_does_not_matter_even_when_huge():
    q = np.array([0.1, -0.2, 0.3, 0.9])
    R = g.quat_to_rotation(q)
    for scale in (1e-300, 1e-3, 1e3, 1e200, 1e307):
        np.testing.assert_allclose(g.quat_to_rotation(q * scale), R, atol=1e-12)
