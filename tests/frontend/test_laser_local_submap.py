"""Local submaps of laser-bayes (frontend.laser.local_submap): slots and merged points."""

import numpy as np

from loopgraph.frontend.geometry import se2
from loopgraph.frontend.laser.local_submap import merge_scans, submap_slots


def test_submap_slots_take_mapped_scans_with_odometry_either_side():
    poses = [se2(0.5 * k, 0.0, 0.0) for k in range(20)]
    assert submap_slots(10, 2, 20, poses) == (8, 9, 10, 11, 12)
    assert submap_slots(1, 2, 20, poses) == (0, 1, 2, 3)  # clipped at the first slot
    assert submap_slots(10, 2, 12, poses) == (8, 9, 10, 11)  # 12 is not mapped yet
    assert submap_slots(10, 0, 20, poses) == (10,)
    poses[9] = None
    assert submap_slots(10, 2, 20, poses) == (8, 10, 11, 12)  # a scan without odometry is left out
    poses[10] = None
    assert submap_slots(10, 2, 20, poses) == (10,)  # nothing to place the others by


def test_merged_scans_of_one_wall_coincide_in_the_centre_frame():
    # a wall at x = 5 m in the world, seen from three poses (turned and shifted)
    wall = np.stack([np.full(11, 5.0), np.linspace(-2.0, 2.0, 11)], axis=1)
    poses = [se2(0.0, 0.0, 0.0), se2(1.0, 0.5, 0.3), se2(-0.5, -1.0, -0.2)]

    def points_of(k):
        R, t = poses[k][:2, :2], poses[k][:2, 2]
        return (wall - t) @ R  # the wall in scan k's own frame

    merged = merge_scans((0, 1, 2), 1, points_of, poses)
    assert merged.shape == (33, 2)
    assert np.allclose(merged[:11], points_of(1))  # the centre's own points first, as they are
    # every point back in the world lies on the wall
    world = merged @ poses[1][:2, :2].T + poses[1][:2, 2]
    assert np.allclose(world[:, 0], 5.0)
    assert np.allclose(np.sort(world[:, 1]), np.sort(np.tile(wall[:, 1], 3)))


def test_icp_targets_cache_scans_and_submaps_and_drop_the_oldest_submap():
    from loopgraph.frontend.laser.local_submap import IcpTargets
    from loopgraph.frontend.types import LaserScan

    angles = np.linspace(-np.pi / 2, np.pi / 2, 91)
    # a wall 4 m ahead of every pose; the poses step 0.5 m sideways along it
    scans = [LaserScan(4.0 / np.maximum(np.cos(angles), 0.2), angles, 30.0) for _ in range(6)]
    poses = [se2(0.0, 0.5 * k, 0.0) for k in range(6)]
    targets = IcpTargets(scans, poses, submap_limit=2)
    alone = targets.scan(2)
    assert targets.around(2, 0, 6) is alone and targets.scan(2) is alone
    merged = targets.around(2, 1, 6)  # slots 1, 2, 3
    assert len(merged[0]) == 3 * len(alone[0]) and targets.around(2, 1, 6) is merged
    # the neighbours' wall points are shifted by the 0.5 m steps, in slot 2's frame
    assert np.allclose(merged[0][len(alone[0]) : 2 * len(alone[0])], alone[0] + [0.0, -0.5])
    targets.around(3, 1, 6)
    targets.around(4, 1, 6)  # a third submap: the first is dropped and built again when asked
    assert targets.around(2, 1, 6) is not merged
