"""Ego poses of a KITTI tracking sequence estimated from its own labels (no GPS/IMU needed).

Between two consecutive frames the camera's motion is the rigid BEV transform that carries the
static labelled objects (parked cars, standing people, poles of Misc boxes) from the later
frame's camera coordinates into the earlier frame's; moving objects are outliers. Per frame
pair: every object seen in both frames proposes the transform that its own centre and heading
imply; the proposal that most objects agree with (within :data:`INLIER_DISTANCE` plus an
allowance for heading noise growing with range) wins; the transform is then refitted by least
squares (Kabsch) on the agreeing objects, twice, keeping those the fit carries to within
:data:`INLIER_DISTANCE`. With fewer than
:data:`MIN_INLIERS` agreeing objects the previous step's motion is kept (constant velocity),
identity at the start. Chaining the steps gives each frame's pose in the frame of frame 0.

Used by :mod:`easypoly.datasets.kitti.nuscenes_export` to put a sequence into a world frame as
nuScenes does with its ego poses, so that parked cars stand still. The estimate is consistent
rather than exact: ground truth and detections are moved by the same poses, so every tracker
sees the same world. Frames: the ground-plane camera frame of
:func:`easypoly.datasets.kitti.frames.camera_to_ground` (x forward, y left); metres, radians.
"""

from __future__ import annotations

import numpy as np

from easypoly.boxes import wrap_angle
from easypoly.datasets.kitti.files import KittiObjects
from easypoly.datasets.kitti.frames import camera_to_ground

__all__ = [
    "EGO_TYPES",
    "INLIER_DISTANCE",
    "MAX_SPEED",
    "MAX_TURN_RATE",
    "MIN_INLIERS",
    "estimate_ego_poses",
    "to_world",
]

#: Label types whose boxes anchor the estimate: rigid, often parked, with reliable headings
#: (people walk in groups and their headings are noisy: a crowd would pass for the world).
EGO_TYPES = ("Car", "Van", "Truck", "Tram", "Misc")
#: m: an object agrees with a proposed motion when the motion carries it within this distance.
INLIER_DISTANCE = 0.25
#: objects that must agree for a step to be estimated (else the previous step is repeated)
MIN_INLIERS = 2
#: m/s and rad/s: faster ego motions are not considered
MAX_SPEED = 40.0
MAX_TURN_RATE = 1.0


def _rotate(xy: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Points (..., 2) turned by ``angle`` (broadcasting over the leading axes) about the origin."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1)


def _rigid(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray]:
    """Least-squares rotation angle and translation (2,) with ``dst ~ R src + t`` (K, 2)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - cs, dst - cd
    angle = float(np.arctan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum()))
    return angle, cd - _rotate(cs[None], angle)[0]


def _step(
    prev: tuple[np.ndarray, np.ndarray],
    curr: tuple[np.ndarray, np.ndarray],
    last: tuple[float, np.ndarray],
    dt: float,
) -> tuple[float, np.ndarray] | None:
    """Motion (angle, translation) carrying frame f+1 coordinates into frame f over ``dt``
    seconds, or None, from the (K, 2) centres and (K,) headings of the K objects seen in both
    frames. Proposals: the previous step's motion ``last`` and standing still (first, so they
    win ties), then each object's own (its heading change and the translation that then lands
    it on itself); motions beyond :data:`MAX_SPEED` / :data:`MAX_TURN_RATE` are not considered."""
    (p, yaw_p), (q, yaw_q) = prev, curr
    if len(p) < MIN_INLIERS:
        return None
    own = wrap_angle(yaw_p - yaw_q)
    angle = np.r_[last[0], 0.0, own]
    shift = np.concatenate([[last[1], [0.0, 0.0]], p - _rotate(q, own)])
    plausible = (np.hypot(*shift.T) <= MAX_SPEED * dt) & (np.abs(angle) <= MAX_TURN_RATE * dt)
    # proposal j applied to object i: R_j q_i + t_j against p_i; a heading is good to a few
    # hundredths of a radian, so the first vote allows for it with the range
    moved = _rotate(q[None], angle[:, None]) + shift[:, None]
    err = np.hypot(*(moved - p[None]).transpose(2, 0, 1))
    votes = (err < INLIER_DISTANCE + 0.03 * np.hypot(*q.T)[None]) & plausible[:, None]
    members = votes[int(np.argmax(votes.sum(axis=1)))]
    for _ in range(3):  # refit on the agreeing objects, keep those the fit carries home
        if members.sum() < MIN_INLIERS:
            return None
        fit_angle, t = _rigid(q[members], p[members])
        members = np.hypot(*(_rotate(q, fit_angle) + t - p).T) < INLIER_DISTANCE
    if members.sum() < MIN_INLIERS:
        return None
    return _rigid(q[members], p[members])


def estimate_ego_poses(
    labels: KittiObjects, n_frames: int, baseline: int = 5, dt: float = 0.1
) -> np.ndarray:
    """(n_frames, 3) pose ``[x, y, yaw]`` of the camera at each frame in the ground-plane camera
    frame of frame 0, from one sequence's label rows (any types; :data:`EGO_TYPES` are used).

    The motion is estimated between frames ``baseline`` apart (``dt`` seconds per frame): over
    half a second a moving car has moved metres off any rigid motion of the parked ones, where
    between consecutive frames it stays within the labels' noise. Frames in between take the
    motion's share of their place (linear in the angle and the translation).
    """
    rows = labels.take(np.isin(labels.obj_type, EGO_TYPES) & (labels.track_id >= 0))
    center, _, yaw = camera_to_ground(rows.location, rows.dimensions, rows.rotation_y)
    by_frame = {int(f): np.flatnonzero(rows.frame == f) for f in np.unique(rows.frame).tolist()}
    poses = np.zeros((n_frames, 3))
    motion = (0.0, np.zeros(2))
    empty = np.zeros(0, dtype=np.int64)
    for f0 in range(0, n_frames - 1, baseline):
        f1 = min(f0 + baseline, n_frames - 1)
        a, b = by_frame.get(f0, empty), by_frame.get(f1, empty)
        _, ia, ib = np.intersect1d(rows.track_id[a], rows.track_id[b], return_indices=True)
        a, b = a[ia], b[ib]
        last = (motion[0] * (f1 - f0) / baseline, motion[1] * (f1 - f0) / baseline)
        step = _step((center[a, :2], yaw[a]), (center[b, :2], yaw[b]), last, (f1 - f0) * dt)
        motion = last if step is None else step
        share = np.arange(1, f1 - f0 + 1) / (f1 - f0)
        poses[f0 + 1 : f1 + 1, :2] = poses[f0, :2] + _rotate(
            share[:, None] * motion[1], poses[f0, 2]
        )
        poses[f0 + 1 : f1 + 1, 2] = wrap_angle(poses[f0, 2] + share * motion[0])
    return poses


def to_world(pose: np.ndarray, xy: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame BEV centres (N, 2) and headings (N,) seen from the poses (N, 3) -> world."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    world = np.stack(
        [pose[:, 0] + c * xy[:, 0] - s * xy[:, 1], pose[:, 1] + s * xy[:, 0] + c * xy[:, 1]],
        axis=1,
    )
    return world, wrap_angle(yaw + pose[:, 2])
