"""Our trajectory metrics equal evo's (the oracle, a test-only dependency) to 1e-6.

Every estimate / reference pair of ``trajectories/`` in the shared data: ATE and RPE
(translation and rotation angle; per frame, per frame over all pairs, per distance) after SE(3)
and Sim(3) alignment, plus association (tolerance and offset), origin alignment and
``n_to_align``. evo's Python API (``evo.core``) computes the reference numbers.
"""

from __future__ import annotations

import copy
import functools
import os

import numpy as np
import pytest

from loopgraph.eval import association, metrics
from loopgraph.eval.trajectory_io import read_trajectory

try:
    from evo.core import metrics as evo_metrics
    from evo.core import sync as evo_sync
    from evo.core.units import Unit
    from evo.tools import file_interface as evo_files
except ImportError as exc:  # evo is in the dev extra; CI must have it
    if os.environ.get("CI", "").lower() == "true":
        raise
    pytest.skip(f"evo (test oracle) not importable: {exc}", allow_module_level=True)

TOL = 1e-6
STATS = ("rmse", "mean", "median", "std", "min", "max")

PAIRS = [
    ("tum/freiburg1_xyz-groundtruth.txt", "tum/freiburg1_xyz-rgbdslam.txt", "tum"),
    ("tum/freiburg1_xyz-groundtruth.txt", "tum/freiburg1_xyz-rgbdslam_drift.txt", "tum"),
    ("tum/fr2_desk_groundtruth.txt", "tum/fr2_desk_ORB.txt", "tum"),
    ("kitti/KITTI_00_gt.txt", "kitti/KITTI_00_ORB.txt", "kitti"),
    ("kitti/KITTI_00_gt.txt", "kitti/KITTI_00_SPTAM.txt", "kitti"),
]
PAIR_IDS = [est.split("/")[1].removesuffix(".txt") for _, est, _ in PAIRS]

# (delta, unit, all_pairs); the distance delta is chosen per dataset scale
RPE_SETTINGS = [(1, "frames", False), (10, "frames", True), ("dist", "m", False)]
DISTANCE = {"tum": 0.5, "kitti": 100.0}


def _evo_read(path, fmt):
    return (
        evo_files.read_tum_trajectory_file(str(path))
        if fmt == "tum"
        else evo_files.read_kitti_poses_file(str(path))
    )


@functools.cache
def _loaded(root: str, index: int):
    """Associated (ours_est, ours_ref, evo_est, evo_ref) of pair ``index``."""
    ref_name, est_name, fmt = PAIRS[index]
    ref_path, est_path = f"{root}/trajectories/{ref_name}", f"{root}/trajectories/{est_name}"
    evo_ref, evo_est = _evo_read(ref_path, fmt), _evo_read(est_path, fmt)
    ours_ref, ours_est = read_trajectory(ref_path, fmt), read_trajectory(est_path, fmt)
    if fmt == "tum":
        evo_ref, evo_est = evo_sync.associate_trajectories(evo_ref, evo_est, max_diff=0.01)
        ours_est, ours_ref = association.associate(ours_est, ours_ref, max_diff=0.01)
    return ours_est, ours_ref, evo_est, evo_ref


def _evo_aligned(evo_est, evo_ref, mode):
    moved = copy.deepcopy(evo_est)  # evo aligns in place
    if mode == "origin":
        moved.align_origin(evo_ref)
    elif mode != "none":
        moved.align(evo_ref, correct_scale=mode == "sim3")
    return moved


def _assert_stats(ours, evo_metric):
    theirs = evo_metric.get_all_statistics()
    for key in STATS:
        assert getattr(ours, key) == pytest.approx(theirs[key], abs=TOL), key


@pytest.fixture(params=range(len(PAIRS)), ids=PAIR_IDS)
def pair(request, shared_data):
    return PAIRS[request.param][2], _loaded(str(shared_data), request.param)


@pytest.mark.parametrize("mode", ["se3", "sim3", "origin", "none"])
def test_ate_equals_evo(pair, mode):
    _, (est, ref, evo_est, evo_ref) = pair
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((evo_ref, _evo_aligned(evo_est, evo_ref, mode)))
    _assert_stats(metrics.ate(est, ref, align=mode), ape)


@pytest.mark.parametrize("mode", ["se3", "sim3"])
@pytest.mark.parametrize("relation", ["translation", "rotation_deg"])
@pytest.mark.parametrize("setting", RPE_SETTINGS, ids=["1frame", "10frames-all", "distance"])
def test_rpe_equals_evo(pair, mode, relation, setting):
    fmt, (est, ref, evo_est, evo_ref) = pair
    delta, unit, all_pairs = setting
    delta = DISTANCE[fmt] if delta == "dist" else delta
    relations = {
        "translation": evo_metrics.PoseRelation.translation_part,
        "rotation_deg": evo_metrics.PoseRelation.rotation_angle_deg,
    }
    rpe = evo_metrics.RPE(
        relations[relation],
        delta=delta,
        delta_unit=Unit.frames if unit == "frames" else Unit.meters,
        all_pairs=all_pairs,
    )
    rpe.process_data((evo_ref, _evo_aligned(evo_est, evo_ref, mode)))
    ours = metrics.rpe(est, ref, relation, delta=delta, delta_unit=unit, all_pairs=all_pairs, align=mode)
    _assert_stats(ours, rpe)


def test_n_to_align_equals_evo(pair):
    _, (est, ref, evo_est, evo_ref) = pair
    moved = copy.deepcopy(evo_est)
    moved.align(evo_ref, correct_scale=True, n=200)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((evo_ref, moved))
    _assert_stats(metrics.ate(est, ref, align="sim3", n_to_align=200), ape)


@pytest.mark.parametrize(("max_diff", "offset"), [(0.01, 0.0), (0.02, 0.005), (0.005, -0.01)])
def test_association_equals_evo(shared_data, max_diff, offset):
    tum = shared_data / "trajectories" / "tum"
    for ref_name, est_name in [
        ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"),
        ("fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
    ]:
        evo_ref = evo_files.read_tum_trajectory_file(str(tum / ref_name))
        evo_est = evo_files.read_tum_trajectory_file(str(tum / est_name))
        evo_ref, evo_est = evo_sync.associate_trajectories(
            evo_ref, evo_est, max_diff=max_diff, offset_2=offset
        )
        est, ref = association.associate(
            read_trajectory(tum / est_name), read_trajectory(tum / ref_name), max_diff=max_diff, offset=offset
        )
        assert len(est) == evo_est.num_poses
        np.testing.assert_allclose(est.positions, evo_est.positions_xyz, atol=1e-12)
        np.testing.assert_allclose(ref.positions, evo_ref.positions_xyz, atol=1e-12)
        np.testing.assert_allclose(ref.stamps, evo_ref.timestamps, atol=1e-6)
