"""The odometry gate of laser-bayes: a heading bias explained, a translated copy not."""

import numpy as np

from loopgraph.frontend.geometry import relative, se2
from loopgraph.frontend.laser.config import LaserBayesConfig
from loopgraph.frontend.laser.verification import (
    heading_bias_levers,
    heading_bias_moments,
    odometry_chi2,
    odometry_excludes,
)

GATE = 11.345  # chi2.ppf(0.99, 3)


def _drive(bias: float, seed: int = 0):
    """A seeded 150 m route of 0.3 m steps and turns; true poses and odometry whose heading gains
    ``bias`` [rad/m] per metre driven. Returns (true (N, 3, 3), odometry (N, 3, 3), path (N,),
    moments (N, 2, 2))."""
    rng = np.random.default_rng(seed)
    steps = 500
    turns = np.where(rng.random(steps) < 0.05, rng.choice([-np.pi / 2, np.pi / 2], steps), 0.0)
    truth, odo = [se2(0.0, 0.0, 0.0)], [se2(0.0, 0.0, 0.0)]
    for turn in turns:
        step = se2(0.3, 0.0, turn)
        truth.append(truth[-1] @ step)
        # half the bias before the translation, half after (as frontend.datasets.odometry_noise)
        odo.append(odo[-1] @ se2(0.0, 0.0, bias * 0.15) @ se2(0.3, 0.0, turn + bias * 0.15))
    odo = np.asarray(odo)
    path, moments = [0.0], [np.zeros((2, 2))]
    for k in range(1, len(odo)):
        d = odo[k][:2, 2] - odo[k - 1][:2, 2]
        length = float(np.linalg.norm(d))
        moments.append(heading_bias_moments(moments[-1], path[-1], d, length))
        path.append(path[-1] + length)
    return np.asarray(truth), odo, np.asarray(path), np.asarray(moments)


def _chi2(truth, odo, path, moments, m, q, T_match_query, correct: bool, quadratic: float = 0.0) -> float:
    config = LaserBayesConfig(odometry_bias_correction=correct, odometry_sigma_xy_quadratic=quadratic)
    levers = heading_bias_levers(odo[m], odo[q], path[m], moments[m], moments[q])
    return odometry_chi2(odo[q], odo[m], path[q] - path[m], T_match_query, config, levers)


def test_levers_explain_the_drift_of_a_heading_bias():
    truth, odo, path, moments = _drive(bias=0.003)
    m, q = 20, 480  # 138 m apart
    T_true = relative(truth[m], truth[q])
    T_odo = relative(odo[m], odo[q])
    raw = np.linalg.norm(T_odo[:2, 2] - T_true[:2, 2])
    bias = 0.003
    levers = heading_bias_levers(odo[m], odo[q], path[m], moments[m], moments[q])
    corrected = T_odo[:2, 2] - bias * levers[0] - 0.5 * bias**2 * levers[1]
    assert raw > 5.0  # the bias alone drifts the odometry by metres
    assert np.linalg.norm(corrected - T_true[:2, 2]) < 0.03 * raw  # the third-order remainder


def test_bias_corrected_gate_keeps_the_true_pose_and_rejects_a_translated_copy():
    truth, odo, path, moments = _drive(bias=0.003)
    m, q = 20, 480
    T_true = relative(truth[m], truth[q])
    twin = se2(12.0, 0.0, 0.0) @ T_true  # the same place shifted by 12 m: an exact copy
    # the linear gate alone rejects the true pose: the bias drifted the odometry too far
    assert _chi2(truth, odo, path, moments, m, q, T_true, correct=False) > GATE
    # the quadratic sigma lets the true pose through, and the copy as well
    assert _chi2(truth, odo, path, moments, m, q, T_true, correct=False, quadratic=3e-4) < GATE
    assert _chi2(truth, odo, path, moments, m, q, twin, correct=False, quadratic=3e-4) < GATE
    # corrected for the bias its heading shows, the linear gate tells them apart
    assert _chi2(truth, odo, path, moments, m, q, T_true, correct=True) < 1.0  # 0.56 of it the heading term
    assert _chi2(truth, odo, path, moments, m, q, twin, correct=True) > GATE


def test_without_bias_the_correction_changes_nothing():
    truth, odo, path, moments = _drive(bias=0.0)
    m, q = 20, 480
    T_true = relative(truth[m], truth[q])
    shifted = se2(1.0, 0.5, 0.05) @ T_true
    on = _chi2(truth, odo, path, moments, m, q, T_true, correct=True)
    assert on < 1e-6
    # a heading residual is read as a bias: it moves the expected position, so the chi-square differs
    assert _chi2(truth, odo, path, moments, m, q, shifted, correct=True) != _chi2(
        truth, odo, path, moments, m, q, shifted, correct=False
    )


def test_prefilter_never_excludes_a_pose_the_gate_passes():
    from scipy.stats import chi2

    truth, odo, path, moments = _drive(bias=0.003, seed=1)
    config = LaserBayesConfig()
    gate = float(chi2.ppf(config.odometry_gate, 3))
    rng = np.random.default_rng(2)
    excluded = 0
    for m, q in rng.integers(0, len(odo), size=(100, 2)):
        m, q = min(m, q), max(m, q)
        levers = heading_bias_levers(odo[m], odo[q], path[m], moments[m], moments[q])
        L = path[q] - path[m]
        if not odometry_excludes(odo[q], odo[m], L, config, gate, levers):
            continue
        excluded += 1
        # the poses ICP may accept closest to passing: for each heading (bias b), the odometry's
        # bias-corrected translation pulled into the disc of radius icp_max_translation
        T_odo = relative(odo[m], odo[q])
        b = np.linspace(-np.pi / L, np.pi / L, 1001)
        t = T_odo[:2, 2] - b[:, None] * levers[0] - 0.5 * (b**2)[:, None] * levers[1]
        t *= np.minimum(1.0, config.icp_max_translation / np.linalg.norm(t, axis=1))[:, None]
        poses = se2(t[:, 0], t[:, 1], np.arctan2(T_odo[1, 0], T_odo[0, 0]) - b * L)
        assert min(odometry_chi2(odo[q], odo[m], L, T, config, levers) for T in poses) > gate
    assert excluded > 20  # the check was exercised


def test_stacked_levers_and_prefilter_equal_each_pair_bit_for_bit():
    from scipy.stats import chi2

    truth, odo, path, moments = _drive(bias=0.003, seed=3)
    config = LaserBayesConfig()
    gate = float(chi2.ppf(config.odometry_gate, 3))
    rng = np.random.default_rng(4)
    q = 450
    slots = np.concatenate([rng.integers(0, q, size=60), [q, q - 1]])  # path 0 at the query itself
    levers = heading_bias_levers(odo[slots], odo[q], path[slots], moments[slots], moments[q])
    single = np.stack([heading_bias_levers(odo[m], odo[q], path[m], moments[m], moments[q]) for m in slots])
    assert np.array_equal(levers, single)
    L = np.abs(path[q] - path[slots])
    stacked = odometry_excludes(odo[q], odo[slots], L, config, gate, levers)
    each = [
        odometry_excludes(odo[q], odo[m], float(d), config, gate, lv)
        for m, d, lv in zip(slots, L, single, strict=True)
    ]
    assert stacked.dtype == bool and stacked.tolist() == each
    assert 10 < sum(each) < len(each) - 10  # both outcomes occur
    # the quadratic sigma's squares round as a single call's (Python float) squares
    quadratic = LaserBayesConfig(odometry_sigma_xy_quadratic=3e-4)
    stacked = odometry_excludes(odo[q], odo[slots], L, quadratic, gate, levers)
    assert stacked.tolist() == [
        odometry_excludes(odo[q], odo[m], float(d), quadratic, gate, lv)
        for m, d, lv in zip(slots, L, single, strict=True)
    ]


def test_stated_sigma_bounds_the_loops_that_cannot_place_themselves():
    from loopgraph.frontend.laser.verification import icp_fit_accepted, stated_sigma
    from loopgraph.frontend.scan_matching import IcpResult

    # information 1e4 / m^2 along y, 2.5e3 along x, times the method's 1e-4: sigmas 1 m and 2 m
    information = np.diag([2.5e3, 1e4, 1e6])
    assert np.isclose(stated_sigma(information, 1e-4), 2.0, rtol=1e-12)
    assert stated_sigma(np.diag([0.0, 1.0, 1.0]), 1.0) == float("inf")  # singular: no position
    config = LaserBayesConfig(icp_max_condition=50.0)
    # the same fit, well and weakly constrained: stated sigmas 0.045 m and 1.41 m
    sharp = IcpResult(se2(0.1, 0.0, 0.0), np.diag([5e6, 5e6, 1e6]), 0.9, 0.02, True, 12)
    weak = IcpResult(se2(0.1, 0.0, 0.0), np.diag([5e3, 5e3, 1e3]), 0.9, 0.02, True, 12)
    assert icp_fit_accepted(sharp, config) and icp_fit_accepted(weak, config)  # no bound by default
    bounded = LaserBayesConfig(icp_max_sigma=0.5)
    assert stated_sigma(sharp.information, 1e-4) < 0.5 < stated_sigma(weak.information, 1e-4)
    assert icp_fit_accepted(sharp, bounded) and not icp_fit_accepted(weak, bounded)
