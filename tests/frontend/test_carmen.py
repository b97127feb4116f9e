"""CARMEN logs: parsing, repairs, odometry modes, the noise model and the real Radish logs."""

from __future__ import annotations

import gzip
import logging

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from loopgraph.frontend.datasets.carmen import CarmenLog, parse_carmen_text, read_carmen
from loopgraph.frontend.datasets.carmen_sequence import beam_angles, carmen_sequence
from loopgraph.frontend.datasets.odometry_noise import OdometryNoise, reference_plus_noise
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import relative, se2, se2_params, wrap_angle

TINY = """\
# message formats defined: PARAM SYNC ODOM FLASER
PARAM robot_front_laser_max 10 nohost 0
ODOM 0 0 0 0 0 0 0.5 host 0.5
ODOM 0.1 0 0 0 0 0 1.0 host 1.0
FLASER 4 1 2 3 10 0 0 0 0 0 0 1.0 host 1.0
ODOM 0 0 0 0 0 0 0 host 0
NEFF 3
ODOM 0.5 0.1 0.1 0 0 0 1.5 host 1.5
ODOM 1.05 0 0.2 0 0 0 2.0 host 2.0
FLASER 4 1.5 2.5 3.5 10 1 0 0.2 1 0 0.2 2.0 host 2.0
ODOM 1 0 0.2 0 0 0 0 host 0
ODOM 1.6 0 0.2 0 0 0 3.0 host 3.0
FLASER 4 1 1 1 1 1.5 0.1 0.25 1.5 0.1 0.25 3.0 host 3.0
ODOM 1.5 0.1 0.25 0 0 0 1e-42 host 1e-42
WEIRD 1 2 3
"""

LOGS = {
    # name: (scans, beams, ODOM records, max range [m])
    "intel": (910, 180, 14541, 81.83),
    "aces": (440, 180, 7814, 50.0),
    "csail": (406, 361, 2394, 81.91),
}


def _write(tmp_path, text, name="tiny.log"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _ate(estimate: np.ndarray, reference: np.ndarray) -> float:
    """RMS position error [m] after the best rigid 2-D alignment (no scale)."""
    a, b = estimate - estimate.mean(0), reference - reference.mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rotation = vt.T @ np.diag([1.0, d]) @ u.T
    return float(np.sqrt(np.mean(np.sum((a @ rotation.T - b) ** 2, axis=1))))


def _increment_errors(sequence) -> tuple[float, float]:
    """Median |translation| [m] and |rotation| [rad] error of odometry vs reference increments."""
    odom = np.array([f.odometry for f in sequence.frames])
    truth = np.array([f.ground_truth for f in sequence.frames])
    error = se2_params(relative(odom[:-1], odom[1:])) - se2_params(relative(truth[:-1], truth[1:]))
    return float(np.median(np.hypot(error[:, 0], error[:, 1]))), float(
        np.median(np.abs(wrap_angle(error[:, 2])))
    )


# ---------------------------------------------------------------------------------- tiny log


def test_parse_tiny_log():
    carmen = parse_carmen_text(TINY, "tiny.log")
    assert carmen.scan_ranges.shape == (3, 4)
    assert carmen.scan_poses[1].tolist() == [1.0, 0.0, 0.2]
    assert carmen.scan_stamps.tolist() == [1.0, 2.0, 3.0]
    assert carmen.front.lines.tolist() == [5, 10, 13]
    assert carmen.rear is None
    assert carmen.odom.shape == (8, 7)
    assert np.all(np.diff(carmen.odom[:, 6]) >= 0) and carmen.odom_was_sorted
    assert carmen.odom_anchor.sum() == 3
    assert carmen.odom_descents == 0 and carmen.odom_duplicates == 0
    assert carmen.params == {"robot_front_laser_max": 10.0}
    assert carmen.skipped == {"NEFF": 1} and carmen.unknown == {"WEIRD": 1}


def test_tiny_sequence_log_odometry_uses_the_stamped_records(tmp_path):
    sequence = carmen_sequence(_write(tmp_path, TINY))
    assert len(sequence) == 3 and sequence.sensors == ("scan", "odometry", "ground_truth")
    odom = se2_params(np.array([f.odometry for f in sequence.frames]))
    assert np.allclose(odom, [[0.1, 0, 0], [1.05, 0, 0.2], [1.6, 0, 0.2]])
    assert sequence.frames[1].scan.max_range == 10.0
    assert sequence.provenance["max_range_source"] == "PARAM robot_front_laser_max"
    assert sequence.provenance["repairs"]["odom_anchor_records"] == 3
    assert sequence.loop_truth is None


def test_tiny_sequence_log_increments(tmp_path):
    sequence = carmen_sequence(_write(tmp_path, TINY), odometry="log-increments")
    odom = np.array([f.odometry for f in sequence.frames])
    step1 = relative(se2(0, 0, 0), se2(1.05, 0, 0.2))  # anchor after scan 0 -> record before scan 1
    step2 = relative(se2(1, 0, 0.2), se2(1.6, 0, 0.2))
    assert np.allclose(odom[1], step1) and np.allclose(odom[2], step1 @ step2)


def test_plain_and_gzip_logs_read_the_same(tmp_path):
    gz = tmp_path / "tiny.log.gz"
    gz.write_bytes(gzip.compress(TINY.encode()))
    plain, packed = read_carmen(_write(tmp_path, TINY)), read_carmen(gz)
    assert np.array_equal(plain.scan_ranges, packed.scan_ranges)
    assert np.array_equal(plain.odom, packed.odom)


def test_rear_laser_and_variable_beam_counts():
    text = TINY + "RLASER 2 1 2 0 0 0 0 0 0 3.5 host 3.5\nFLASER 2 1 1 2 0 0 2 0 0 4.0 host 4.0\n"
    carmen = parse_carmen_text(text)
    assert len(carmen.rear) == 1 and carmen.rear.ranges.shape == (1, 2)
    assert isinstance(carmen.scan_ranges, tuple) and [len(r) for r in carmen.scan_ranges] == [4, 4, 4, 2]


@pytest.mark.parametrize(
    ("old", "new", "message", "line"),
    [
        ("FLASER 4 1 2 3 10 0 0 0 0 0 0 1.0 host 1.0", "FLASER 4 1 2 3", "needs 15 fields, got 5", 5),
        ("2.5", "abc", "non-numeric field 'abc'", 10),
        ("2.5", "nan", "NaN or inf", 10),
        ("2.5", "-inf", "NaN or inf", 10),
        ("2.5", "1e999", "NaN or inf", 10),
        ("2.5", "-2.5", "negative range", 10),
        ("FLASER 4 1.5", "FLASER 0 1.5", "must be positive, got 0", 10),
        ("FLASER 4 1.5", "FLASER -3 1.5", "must be positive, got -3", 10),
        ("FLASER 4 1.5", "FLASER four 1.5", "'four' is not an integer", 10),
        ("ODOM 0.5 0.1 0.1 0 0 0 1.5 host 1.5", "ODOM 0.5 0.1", "ODOM needs 10 fields", 8),
        ("ODOM 0.5 0.1 0.1 0 0 0 1.5 host 1.5", "ODOM 0.5 0.1 x 0 0 0 1.5 host 1.5", "'x'", 8),
        ("PARAM robot_front_laser_max 10 nohost 0", "PARAM robot_front_laser_max", "PARAM", 2),
    ],
)
def test_bad_lines_raise_data_error_with_file_and_line(tmp_path, old, new, message, line):
    assert old in TINY
    path = _write(tmp_path, TINY.replace(old, new, 1))
    with pytest.raises(DataError, match=message) as info:
        read_carmen(path)
    assert info.value.line == line and str(info.value).startswith(f"{path}:{line}: ")


def test_file_level_errors(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        read_carmen(tmp_path / "missing.log")
    with pytest.raises(DataError, match="no FLASER"):
        read_carmen(_write(tmp_path, "ODOM 0 0 0 0 0 0 1 h 1\n"))
    packed = gzip.compress(TINY.encode())
    truncated = tmp_path / "truncated.log.gz"
    truncated.write_bytes(packed[:-12])
    with pytest.raises(DataError, match="gzip"):
        read_carmen(truncated)
    corrupt = tmp_path / "corrupt.log.gz"
    corrupt.write_bytes(packed[:10] + bytes(b ^ 0xFF for b in packed[10:40]) + packed[40:])
    with pytest.raises(DataError, match="gzip"):
        read_carmen(corrupt)


_JUNK = st.sampled_from(["nan", "x", "", "inf", "-1", "0", "1e999", "FLASER", "ODOM", "#", "3.5"])


@st.composite
def _mutated_logs(draw):
    lines = TINY.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        k = draw(st.integers(0, len(lines) - 1))
        tokens = lines[k].split(" ")
        action = draw(st.sampled_from(["truncate", "replace", "drop", "shuffle", "duplicate"]))
        if action == "truncate":
            lines[k] = lines[k][: draw(st.integers(0, len(lines[k])))]
        elif action == "replace":
            tokens[draw(st.integers(0, len(tokens) - 1))] = draw(_JUNK)
            lines[k] = " ".join(tokens)
        elif action == "drop" and len(tokens) > 1:
            del tokens[draw(st.integers(0, len(tokens) - 1))]
            lines[k] = " ".join(tokens)
        elif action == "shuffle":
            lines = draw(st.permutations(lines))
        else:
            lines.insert(k, lines[k])
    return "\n".join(lines) + "\n"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=_mutated_logs())
def test_mutated_logs_parse_or_raise_data_error(tmp_path, text):
    path = _write(tmp_path, text, "mutated.log")
    try:
        carmen = read_carmen(path)
    except DataError as error:
        assert str(error).startswith(str(path))
        return
    assert isinstance(carmen, CarmenLog) and len(carmen.front) >= 1
    for mode in ("log", "log-increments", "reference+noise"):
        sequence = carmen_sequence(path, odometry=mode)
        stamps = [f.stamp for f in sequence.frames]
        assert len(sequence) == len(carmen.front) and np.all(np.diff(stamps) > 0)


# ---------------------------------------------------------------------------------- noise model


def _square_path(n=60) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n)
    return se2(5 * np.cos(t), 5 * np.sin(t), t + np.pi / 2)


def test_zero_noise_reproduces_the_reference():
    zero = OdometryNoise(alpha1=0, alpha2=0, alpha3=0, alpha4=0, heading_bias=0, scale_bias=0)
    poses = _square_path()
    poses[10] = poses[9] @ se2(0.001, -0.002, 0.3)  # an in-place rotation below min_translation
    out = reference_plus_noise(poses, zero, seed=3)
    assert np.allclose(out, poses, atol=1e-9)


def test_noise_is_deterministic_per_seed():
    poses = _square_path()
    a = reference_plus_noise(poses, OdometryNoise(), seed=1)
    assert np.array_equal(a, reference_plus_noise(poses, OdometryNoise(), seed=1))
    assert not np.allclose(a, reference_plus_noise(poses, OdometryNoise(), seed=2))
    assert np.array_equal(a[0], poses[0])


def test_biases_alone_are_systematic():
    poses = se2(np.arange(11.0), np.zeros(11), np.zeros(11))  # 10 m straight line
    scale = OdometryNoise(alpha1=0, alpha2=0, alpha3=0, alpha4=0, heading_bias=0, scale_bias=0.1)
    assert reference_plus_noise(poses, scale)[-1, 0, 2] == pytest.approx(11.0)
    turn = OdometryNoise(alpha1=0, alpha2=0, alpha3=0, alpha4=0, heading_bias=0.01, scale_bias=0)
    assert se2_params(reference_plus_noise(poses, turn)[-1])[2] == pytest.approx(0.1)


def test_noise_parameters_are_validated():
    with pytest.raises(ValueError, match="alpha1"):
        OdometryNoise(alpha1=-0.1)
    with pytest.raises(ValueError, match="scale_bias"):
        OdometryNoise(scale_bias=-1.0)
    with pytest.raises(ValueError, match="odometry"):
        carmen_sequence("unused.log", odometry="raw")


# ---------------------------------------------------------------------------------- real logs


@pytest.fixture(scope="module")
def logs(shared_data):
    return {name: read_carmen(shared_data / "carmen" / f"{name}-corrected.log.gz") for name in LOGS}


@pytest.fixture(scope="module")
def sequences(shared_data):
    out = {}
    for name in LOGS:
        for mode in ("log", "log-increments"):
            out[name, mode] = carmen_sequence(
                shared_data / "carmen" / f"{name}-corrected.log.gz", odometry=mode
            )
    return out


@pytest.mark.parametrize("name", LOGS)
def test_counts_match_the_readme(logs, sequences, name):
    scans, beams, records, max_range = LOGS[name]
    carmen = logs[name]
    assert carmen.scan_ranges.shape == (scans, beams)
    assert carmen.odom.shape == (records, 7)
    assert carmen.skipped == {"NEFF": scans} and carmen.unknown == {}
    assert carmen.odom_anchor.sum() == scans  # one anchor copy after every FLASER line
    assert np.all(carmen.scan_odom == carmen.scan_poses)  # corrected logs: both triples agree
    sequence = sequences[name, "log"]
    assert len(sequence) == scans
    assert sequence.frames[0].scan.max_range == max_range
    assert np.all(np.diff([f.stamp for f in sequence.frames]) > 0)


def test_timestamp_repairs(logs, sequences):
    assert logs["intel"].odom_descents == 629 and logs["intel"].odom_duplicates == 2483
    assert logs["aces"].odom_descents == 0 and logs["aces"].odom_duplicates == 0
    assert logs["csail"].odom_duplicates == 1986
    assert all(carmen.odom_was_sorted for carmen in logs.values())
    intel, csail = sequences["intel", "log"].provenance, sequences["csail", "log"].provenance
    assert intel["stamp_source"] == "timestamp" and intel["repairs"]["stamps_moved_forward"] == 4
    assert intel["odometry_source"] == "odom-nearest-stamp" and intel["max_stamp_gap"] == 0.0
    assert len(np.unique(logs["csail"].scan_stamps)) == 2  # printed as 1.13486e+09 / 1.13487e+09
    assert csail["stamp_source"] == "index" and csail["odometry_source"] == "flaser-odom-fields"
    assert sequences["csail", "log"].frames[5].stamp == 5.0


def test_csail_fov_param_and_angles(logs, sequences):
    assert logs["csail"].params["laser_front_laser_fov"] == pytest.approx(np.pi, abs=1e-5)
    assert logs["csail"].params["laser_front_laser_resolution"] == 0.5
    angles = sequences["csail", "log"].frames[0].scan.angles
    assert np.allclose(np.diff(angles), np.deg2rad(0.5), atol=1e-6)
    assert angles[0] == pytest.approx(-np.pi / 2, abs=1e-5) and angles[-1] == pytest.approx(
        np.pi / 2, abs=1e-5
    )


def test_beam_angles():
    assert np.allclose(np.rad2deg(beam_angles(180)), np.arange(-90, 90))
    assert np.allclose(np.rad2deg(beam_angles(361)), np.arange(-90, 90.25, 0.5))


def _alignment(carmen, angles) -> float:
    """Fraction of scan k+1's end points within 5 cm of scan k's, moved with the corrected poses."""
    ranges = carmen.scan_ranges
    poses = se2(*carmen.scan_poses.T)
    steps = relative(poses[:-1], poses[1:])
    usable = ranges < 20.0
    points = np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], -1)
    hits = total = 0
    for k in range(len(steps)):
        a, b = points[k][usable[k]], points[k + 1][usable[k + 1]]
        b = b @ steps[k][:2, :2].T + steps[k][:2, 2]
        hits += int(np.sum(cKDTree(a).query(b)[0] < 0.05))
        total += len(b)
    return hits / total


def test_beam_angle_convention_aligns_best_on_intel(logs):
    carmen = logs["intel"]
    chosen = _alignment(carmen, beam_angles(180))
    centred = _alignment(carmen, beam_angles(180) + np.deg2rad(0.5))
    endpoints = _alignment(carmen, np.linspace(-np.pi / 2, np.pi / 2, 180))
    reversed_ = _alignment(carmen, beam_angles(180)[::-1])
    narrow = _alignment(carmen, beam_angles(180, np.deg2rad(100)))
    assert chosen == pytest.approx(0.669, abs=0.002)
    assert chosen > centred > endpoints
    assert reversed_ < 0.1 and narrow < 0.2


# measured medians of |odometry increment - reference increment|: (translation [m], rotation [rad])
INCREMENT_ERRORS = {
    ("intel", "log"): (0.0705, 0.0328),
    ("aces", "log"): (0.0722, 0.0219),
    ("csail", "log"): (0.0, 0.0),  # broken stamps: FLASER's odom fields, i.e. the reference
    ("intel", "log-increments"): (0.0528, 0.0447),
    ("aces", "log-increments"): (0.0512, 0.0126),
    ("csail", "log-increments"): (0.0892, 0.0750),
}
# measured ATE [m] after rigid alignment
ATE = {
    ("intel", "log"): 0.066,
    ("aces", "log"): 0.072,
    ("intel", "log-increments"): 24.02,
    ("aces", "log-increments"): 5.42,
    ("csail", "log-increments"): 5.66,
}


@pytest.mark.parametrize("key", INCREMENT_ERRORS)
def test_odometry_increment_errors(sequences, key):
    translation, rotation = _increment_errors(sequences[key])
    expected = INCREMENT_ERRORS[key]
    assert translation == pytest.approx(expected[0], abs=5e-4)
    assert rotation == pytest.approx(expected[1], abs=5e-4)


@pytest.mark.parametrize("key", ATE)
def test_odometry_ate(sequences, key):
    sequence = sequences[key]
    odom = np.array([f.odometry[:2, 2] for f in sequence.frames])
    truth = np.array([f.ground_truth[:2, 2] for f in sequence.frames])
    assert _ate(odom, truth) == pytest.approx(ATE[key], rel=0.01)


def test_reference_plus_noise_on_intel(shared_data, caplog):
    path = shared_data / "carmen" / "intel-corrected.log.gz"
    with caplog.at_level(logging.WARNING, logger="loopgraph.frontend.datasets.carmen"):
        first = carmen_sequence(path, odometry="reference+noise", seed=0)
    assert "ODOM records sorted by time" in caplog.text
    assert first.provenance["seed"] == 0
    assert first.provenance["noise"] == {
        "alpha1": 0.005,
        "alpha2": 0.005,
        "alpha3": 0.02,
        "alpha4": 0.002,
        "heading_bias": 0.003,
        "scale_bias": 0.01,
        "min_translation": 0.01,
    }
    truth = np.array([f.ground_truth for f in first.frames])
    ates = [
        _ate(reference_plus_noise(truth, OdometryNoise(), seed)[:, :2, 2], truth[:, :2, 2])
        for seed in range(10)
    ]
    assert ates[0] == pytest.approx(2.36, abs=0.01)
    assert 2.0 <= min(ates) and max(ates) <= 6.0
    assert 3.0 <= np.median(ates) <= 5.0
    zero = OdometryNoise(alpha1=0, alpha2=0, alpha3=0, alpha4=0, heading_bias=0, scale_bias=0)
    assert np.allclose(reference_plus_noise(truth, zero, 0), truth, atol=1e-9)
