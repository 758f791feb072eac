"""Ego poses of a KITTI sequence from its labels, and the converter's world frame and velocities."""

from __future__ import annotations

import numpy as np
import pytest
from shared_data import KITTI, needs_kitti

from easypoly.boxes import wrap_angle
from easypoly.datasets.kitti.ego_motion import estimate_ego_poses, to_world
from easypoly.datasets.kitti.files import KittiObjects
from easypoly.datasets.kitti.frames import ground_to_camera


def _labels(world_xy, world_yaw, poses, types, track_ids) -> KittiObjects:
    """Label rows of objects at world poses (K, F, 2) / (K, F), seen from camera ``poses``
    (F, 3), as KITTI writes them (camera frame)."""
    rows = []
    for k in range(world_xy.shape[0]):
        for f in range(world_xy.shape[1]):
            x, y, heading = poses[f]
            c, s = np.cos(-heading), np.sin(-heading)
            d = world_xy[k, f] - [x, y]
            cam_xy = [c * d[0] - s * d[1], s * d[0] + c * d[1]]
            center = np.array([[cam_xy[0], cam_xy[1], -0.9]])
            size = np.array([[1.8, 4.2, 1.5]])
            loc, dims, ry = ground_to_camera(center, size, wrap_angle([world_yaw[k, f] - heading]))
            rows.append((f, track_ids[k], types[k], loc[0], dims[0], ry[0]))
    n = len(rows)
    return KittiObjects(
        frame=np.array([r[0] for r in rows], dtype=np.int64),
        track_id=np.array([r[1] for r in rows], dtype=np.int64),
        obj_type=np.array([r[2] for r in rows]),
        truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64),
        alpha=np.zeros(n),
        bbox=np.zeros((n, 4)),
        dimensions=np.array([r[4] for r in rows]),
        location=np.array([r[3] for r in rows]),
        rotation_y=np.array([r[5] for r in rows]),
        score=np.full(n, np.nan),
    )


def _drive(n_frames=40, speed=8.0, turn=0.15, dt=0.1):
    """Camera poses (F, 3) of a car driving a constant-curvature arc."""
    t = np.arange(n_frames) * dt
    yaw = turn * t
    x = np.where(turn, speed / turn * np.sin(yaw), speed * t)
    y = np.where(turn, speed / turn * (1 - np.cos(yaw)), 0.0)
    return np.stack([x, y, yaw], axis=1)


def test_parked_cars_give_the_camera_path_and_movers_are_ignored():
    poses = _drive()
    rng = np.random.default_rng(0)
    n_frames = len(poses)
    parked = rng.uniform([5, -15], [60, 15], (6, 2))
    movers = rng.uniform([10, -10], [40, 10], (3, 2))
    xy = np.concatenate(
        [
            np.repeat(parked[:, None], n_frames, axis=1),
            movers[:, None] + np.arange(n_frames)[None, :, None] * np.array([1.2, 0.4]),
        ]
    )
    yaw = np.concatenate([np.full((6, n_frames), 0.4), np.full((3, n_frames), 0.32)])
    labels = _labels(xy, yaw, poses, ["Car"] * 6 + ["Van"] * 3, np.arange(9))
    got = estimate_ego_poses(labels, n_frames)
    # the estimate is in the frame of frame 0's camera: compare relative poses
    c, s = np.cos(-poses[0, 2]), np.sin(-poses[0, 2])
    rel = poses[:, :2] - poses[0, :2]
    want = np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], axis=1)
    # exact at the estimate's baseline (every 5th frame), a chord of the arc in between
    key = np.arange(0, len(poses), 5)
    np.testing.assert_allclose(got[key, :2], want[key], atol=1e-6)
    np.testing.assert_allclose(got[key, 2], wrap_angle(poses[key, 2] - poses[0, 2]), atol=1e-9)
    np.testing.assert_allclose(got[:, :2], want, atol=0.05)
    # parked cars stand still in the estimated world frame at the key frames
    world, _ = to_world(got[labels.frame], *_camera_xy_yaw(labels))
    on_key = labels.frame % 5 == 0
    for k in range(6):
        sel = (labels.track_id == k) & on_key
        assert np.ptp(world[sel], axis=0).max() < 1e-6


def _camera_xy_yaw(labels):
    from easypoly.datasets.kitti.frames import camera_to_ground

    center, _, yaw = camera_to_ground(labels.location, labels.dimensions, labels.rotation_y)
    return center[:, :2], yaw


def test_standing_still_among_walkers_and_too_few_anchors():
    """People are no anchors (they walk in groups): a camera that stands still among walkers
    stays still; with fewer than two parked objects the last motion (here: none) is kept."""
    n_frames = 30
    poses = np.zeros((n_frames, 3))
    walkers = np.array([[8.0, 2.0], [9.0, 3.0], [10.0, 1.0]])
    xy = walkers[:, None] + np.arange(n_frames)[None, :, None] * np.array([0.15, 0.0])
    labels = _labels(
        np.concatenate([xy, np.full((1, n_frames, 2), 20.0)]),
        np.zeros((4, n_frames)),
        poses,
        ["Pedestrian"] * 3 + ["Car"],
        np.arange(4),
    )
    np.testing.assert_array_equal(estimate_ego_poses(labels, n_frames), 0.0)


@needs_kitti
@pytest.mark.kitti
def test_real_city_sequence_puts_parked_cars_at_rest():
    """Sequence 0001 (a street lined with parked cars): in the estimated world frame most car
    tracks stand still (median speed < 0.5 m/s), in the camera frame none does."""
    from easypoly.datasets.kitti.files import read_labels

    labels = read_labels(KITTI / "label_02" / "0001.txt")
    poses = estimate_ego_poses(labels, 447)
    cars = labels.take(np.isin(labels.obj_type, ["Car", "Van"]))
    xy, yaw = _camera_xy_yaw(cars)
    world, _ = to_world(poses[cars.frame], xy, yaw)
    still = []
    for track in np.unique(cars.track_id):
        sel = np.flatnonzero(cars.track_id == track)
        if len(sel) >= 6:
            step = np.linalg.norm(np.diff(world[sel], axis=0), axis=1) / np.diff(cars.frame[sel])
            still.append(np.median(step) * 10 < 0.5)
    assert np.mean(still) > 0.8
