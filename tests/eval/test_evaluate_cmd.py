"""``loopgraph evaluate``: the JSON object and the table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from loopgraph.eval import metrics
from loopgraph.eval.cli import main
from loopgraph.eval.kitti_drift import KITTI_LENGTHS, kitti_drift
from loopgraph.eval.trajectory_io import write_kitti, write_tum
from loopgraph.frontend.geometry import se3, so3_exp
from loopgraph.frontend.types import Trajectory

KEYS = {"rmse", "mean", "median", "std", "min", "max"}


def _pair(n=60, seed=1):
    rng = np.random.default_rng(seed)
    ref_pos = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    ref = Trajectory(np.arange(n) * 0.1, se3(so3_exp(rng.normal(scale=0.3, size=(n, 3))), ref_pos))
    est = Trajectory(
        ref.stamps + 0.002, se3(ref.poses[:, :3, :3], 1.5 * ref_pos + rng.normal(scale=0.1, size=(n, 3)))
    )
    return est, ref


def test_json_has_ate_and_rpe(tmp_path, capsys):
    est, ref = _pair()
    write_tum(tmp_path / "est.tum", est)
    write_tum(tmp_path / "ref.tum", ref)
    assert (
        main(["evaluate", str(tmp_path / "est.tum"), str(tmp_path / "ref.tum"), "--align", "sim3", "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert KEYS <= set(out["ate"]) and KEYS <= set(out["rpe"])
    assert out["ate"]["rmse"] == pytest.approx(metrics.ate(est, ref, "sim3").rmse, abs=1e-12)
    assert out["rpe"]["rmse"] == pytest.approx(metrics.rpe(est, ref, align="sim3").rmse, abs=1e-12)


def test_kitti_table(tmp_path, capsys):
    est, ref = _pair()
    write_kitti(tmp_path / "est.txt", est)
    write_kitti(tmp_path / "ref.txt", ref)
    assert main(["evaluate", str(tmp_path / "est.txt"), str(tmp_path / "ref.txt"), "--format", "kitti"]) == 0
    out = capsys.readouterr().out
    assert "ATE [m]" in out and "RPE rot [deg]" in out
    write_kitti(tmp_path / "short.txt", Trajectory(est.stamps[:10], est.poses[:10]))
    assert (
        main(["evaluate", str(tmp_path / "short.txt"), str(tmp_path / "ref.txt"), "--format", "kitti"]) == 2
    )


def test_kitti_drift_of_a_scaled_run():
    # A straight 1 km run whose estimate is 1 % too long: 1 % translation drift, no rotation drift.
    n = 1001
    pos = np.c_[np.arange(n, dtype=float), np.zeros(n), np.zeros(n)]
    ref = Trajectory(np.arange(n, dtype=float), se3(np.tile(np.eye(3), (n, 1, 1)), pos))
    est = Trajectory(ref.stamps, se3(ref.poses[:, :3, :3], 1.01 * pos))
    d = kitti_drift(est, ref)
    # Each segment spans the first frame past the length: (L + 1) m of reference, error 0.01 (L + 1).
    expected = np.mean(
        [
            0.01 * (length + 1) / length
            for length in KITTI_LENGTHS
            for _ in range(0, n, 10)
            if _ + length + 1 < n
        ]
    )
    assert d["t_err_percent"] == pytest.approx(100 * expected, rel=1e-9)
    assert d["r_err_deg_per_100m"] == pytest.approx(0.0, abs=1e-9)


def test_revisit_drift_measures_relative_error():
    n = 5
    pos = np.c_[np.arange(n, dtype=float), np.zeros(n), np.zeros(n)]
    ref = Trajectory(np.arange(n, dtype=float), se3(np.tile(np.eye(3), (n, 1, 1)), pos))
    est_pos = pos.copy()
    est_pos[4] += [0.0, 0.3, 0.4]
    est = Trajectory(ref.stamps, se3(ref.poses[:, :3, :3], est_pos))
    r = metrics.revisit_drift(est, ref, np.array([[4, 0], [3, 1]]))
    np.testing.assert_allclose(r.translation, [0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(r.distance, [4.0, 2.0])
