"""Umeyama alignment, ATE, error statistics and loop precision / recall."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from loopgraph.eval import alignment, loop_metrics, metrics
from loopgraph.frontend.geometry import se2, se3, so3_exp
from loopgraph.frontend.types import Trajectory


def _random_rotation(rng: np.random.Generator, d: int) -> np.ndarray:
    if d == 2:
        a = rng.uniform(-np.pi, np.pi)
        return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return so3_exp(rng.normal(size=3))


def _random_trajectory(n: int, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    poses = se3(so3_exp(rng.normal(scale=0.5, size=(n, 3))), np.cumsum(rng.normal(size=(n, 3)), axis=0))
    return Trajectory(np.arange(n, dtype=float), poses)


def _moved(traj: Trajectory, T: np.ndarray, scale: float = 1.0) -> Trajectory:
    """``traj`` under the similarity (T rotation / translation, scale on positions)."""
    R, t = T[:3, :3], T[:3, 3]
    return Trajectory(traj.stamps, se3(R @ traj.poses[:, :3, :3], scale * traj.positions @ R.T + t))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    d=st.sampled_from([2, 3]),
    n=st.integers(4, 40),
    with_scale=st.booleans(),
)
def test_umeyama_recovers_a_known_similarity(seed, d, n, with_scale):
    rng = np.random.default_rng(seed)
    src = rng.normal(scale=5.0, size=(n, d))
    R = _random_rotation(rng, d)
    t = rng.normal(scale=10.0, size=d)
    s = rng.uniform(0.2, 5.0) if with_scale else 1.0
    dst = s * src @ R.T + t
    R_est, t_est, s_est = alignment.umeyama_alignment(src, dst, with_scale=with_scale)
    np.testing.assert_allclose(R_est, R, atol=1e-9)
    np.testing.assert_allclose(t_est, t, atol=1e-8)
    assert s_est == pytest.approx(s, rel=1e-10)
    assert np.linalg.det(R_est) == pytest.approx(1.0)


def test_umeyama_never_returns_a_reflection():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(30, 3))
    dst = src * np.array([1.0, 1.0, -1.0])  # a mirror image: best orthogonal map is a reflection
    R, _, _ = alignment.umeyama_alignment(src, dst)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_umeyama_rejects_bad_input():
    with pytest.raises(ValueError, match="shape"):
        alignment.umeyama_alignment(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="scale"):
        alignment.umeyama_alignment(np.ones((4, 3)), np.ones((4, 3)), with_scale=True)


def test_ate_is_zero_after_se3_alignment_of_a_rigid_copy():
    ref = _random_trajectory(60)
    T = se3(so3_exp(np.array([0.3, -0.7, 1.1])), np.array([5.0, -2.0, 3.0]))
    est = _moved(ref, T)
    assert metrics.ate(est, ref, align="se3").rmse < 1e-9
    assert metrics.ate(est, ref, align="none").rmse > 1.0
    aligned = alignment.align(est, ref, "se3")
    np.testing.assert_allclose(aligned.poses, ref.poses, atol=1e-9)
    np.testing.assert_array_equal(aligned.stamps, est.stamps)


def test_sim3_recovers_scale_and_se3_does_not():
    ref = _random_trajectory(40, seed=1)
    T = se3(so3_exp(np.array([0.1, 0.2, -0.4])), np.array([1.0, 2.0, 3.0]))
    est = _moved(ref, T, scale=0.25)
    assert metrics.ate(est, ref, align="sim3").max < 1e-9
    assert metrics.ate(est, ref, align="se3").rmse > 0.1
    np.testing.assert_allclose(alignment.align(est, ref, "sim3").poses, ref.poses, atol=1e-9)


def test_se2_alignment_moves_only_x_y_and_yaw():
    rng = np.random.default_rng(2)
    n = 30
    planar = se2(rng.normal(size=n), rng.normal(size=n), rng.uniform(-3, 3, n))
    ref_poses = np.zeros((n, 4, 4))
    ref_poses[:, :2, :2], ref_poses[:, :2, 3] = planar[:, :2, :2], planar[:, :2, 2]
    ref_poses[:, 2, 2] = ref_poses[:, 3, 3] = 1.0
    ref_poses[:, 2, 3] = rng.normal(size=n)  # heights that a planar alignment must not touch
    ref = Trajectory(np.arange(n, dtype=float), ref_poses)
    yaw = se3(so3_exp(np.array([0.0, 0.0, 0.8])), np.array([3.0, -4.0, 0.0]))
    est = _moved(ref, yaw)
    aligned = alignment.align(est, ref, "se2")
    np.testing.assert_allclose(aligned.poses, ref.poses, atol=1e-9)
    # A shift in z is out of reach of the planar alignment but not of the rigid one.
    lifted = _moved(ref, se3(np.eye(3), np.array([0.0, 0.0, 2.0])))
    assert metrics.ate(lifted, ref, align="se2").mean == pytest.approx(2.0)
    assert metrics.ate(lifted, ref, align="se3").mean < 1e-9


def test_align_checks_mode_and_length():
    ref = _random_trajectory(10)
    with pytest.raises(ValueError, match="mode"):
        alignment.align(ref, ref, "affine")
    short = Trajectory(ref.stamps[:5], ref.poses[:5])
    with pytest.raises(ValueError, match="same length"):
        alignment.align(short, ref, "se3")
    assert alignment.align(ref, ref, "none") is ref


def test_error_stats_on_a_hand_computed_example():
    stats = metrics.ErrorStats.from_errors(np.array([1.0, 2.0, 3.0, 4.0]))
    assert stats.rmse == pytest.approx(np.sqrt(30.0 / 4.0))
    assert stats.mean == 2.5
    assert stats.median == 2.5
    assert stats.std == pytest.approx(np.sqrt(1.25))  # population std: mean of (1.5², 0.5², 0.5², 1.5²)
    assert (stats.min, stats.max) == (1.0, 4.0)
    assert stats.as_dict() == {
        "rmse": stats.rmse, "mean": 2.5, "median": 2.5, "std": stats.std, "min": 1.0, "max": 4.0,
    }
    with pytest.raises(ValueError, match="non-empty"):
        metrics.ErrorStats.from_errors(np.array([]))
    with pytest.raises(ValueError, match="NaN"):
        metrics.ErrorStats.from_errors(np.array([1.0, np.nan]))


def _truth() -> np.ndarray:
    truth = np.zeros((10, 10), dtype=bool)
    truth[5, 1] = True  # query 5 revisits frame 1
    truth[6, [2, 3]] = True
    truth[8, 4] = True
    truth[9, 0] = True
    return truth


def test_precision_recall_exact_matches():
    pairs = np.array([[5, 1], [6, 3], [6, 2], [7, 2], [9, 4]])
    out = loop_metrics.loop_precision_recall(pairs, _truth())
    # True: (5,1), (6,3), (6,2); false: (7,2) (no loop at 7), (9,4) (9 revisits 0).
    assert out["true_positives"] == 3
    assert out["false_positives"] == 2
    assert out["precision"] == pytest.approx(3 / 5)
    assert out["queries_with_loops"] == 4  # rows 5, 6, 8, 9
    assert out["queries_detected"] == 2  # rows 5 and 6
    assert out["recall"] == pytest.approx(2 / 4)


def test_precision_recall_with_tolerance():
    pairs = np.array([[5, 2], [8, 6], [9, 1], [9, 3]])
    exact = loop_metrics.loop_precision_recall(pairs, _truth(), tolerance=0)
    assert exact["true_positives"] == 0
    one = loop_metrics.loop_precision_recall(pairs, _truth(), tolerance=1)
    # (5,2) ~ (5,1) and (9,1) ~ (9,0); (8,6) is two frames from (8,4); (9,3) is three from (9,0).
    assert one["true_positives"] == 2
    assert one["recall"] == pytest.approx(2 / 4)
    two = loop_metrics.loop_precision_recall(pairs, _truth(), tolerance=2)
    assert two["true_positives"] == 3
    assert two["recall"] == pytest.approx(3 / 4)


def test_precision_is_undefined_without_accepted_pairs():
    # nothing accepted: no precision to speak of (None, JSON null), and nothing found (recall 0)
    out = loop_metrics.loop_precision_recall(np.zeros((0, 2), dtype=int), _truth())
    assert out["precision"] is None
    assert out["recall"] == 0.0
    assert (out["true_positives"], out["false_positives"]) == (0, 0)
    empty_list = loop_metrics.loop_precision_recall(np.array([]), np.zeros((3, 3), dtype=bool))
    found = (empty_list["precision"], empty_list["recall"], empty_list["queries_with_loops"])
    assert found == (None, None, 0)


@pytest.mark.parametrize(
    ("pairs", "truth", "tolerance", "words"),
    [
        (np.array([[1, 2, 3]]), np.zeros((4, 4), bool), 0, r"\(K, 2\)"),
        (np.array([[1, 4]]), np.zeros((4, 4), bool), 0, "outside"),
        (np.array([[-1, 0]]), np.zeros((4, 4), bool), 0, "outside"),
        (np.array([[1.5, 0.0]]), np.zeros((4, 4), bool), 0, "integer"),
        (np.array([[1, 0]]), np.zeros((4, 3), bool), 0, "square"),
        (np.array([[1, 0]]), np.zeros((4, 4)), 0, "boolean"),
        (np.array([[1, 0]]), np.zeros((4, 4), bool), -1, "tolerance"),
    ],
)
def test_precision_recall_validates_input(pairs, truth, tolerance, words):
    with pytest.raises(ValueError, match=words):
        loop_metrics.loop_precision_recall(pairs, truth, tolerance=tolerance)
