"""KITTI labels as nuScenes ground truth: classes, checks, lidar points, velocities, attributes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from easypoly.boxes import wrap_angle
from easypoly.datasets.kitti.ego_motion import to_world
from easypoly.datasets.kitti.files import KittiObjects, read_labels
from easypoly.datasets.kitti.frames import camera_to_ground
from easypoly.datasets.kitti.nuscenes_layout import SceneLayout
from easypoly.errors import InputError
from easypoly.geometry.corners import corners_bev
from easypoly.sim.truth import ATTR, CAT, WorldTruth

#: KITTI label type -> nuScenes category.
LABEL_CATEGORY: dict[str, str] = {
    "Car": "vehicle.car",
    "Van": "vehicle.car",
    "Pedestrian": "human.pedestrian.adult",
    "Person": "human.pedestrian.adult",
    "Person_sitting": "human.pedestrian.adult",
    "Cyclist": "vehicle.bicycle",
}
DROPPED_TYPES = frozenset({"Truck", "Tram", "Misc", "DontCare"})

LIDAR_VERTICAL_RES = np.radians(0.4)
LIDAR_HORIZONTAL_RES = np.radians(0.08)
LIDAR_ELEVATION = (np.radians(-24.8), np.radians(2.0))  # vertical field of view
#: Share of the returns kept per KITTI occlusion level (0 visible, 1 partly, 2 largely, 3 unknown).
OCCLUSION_FACTOR = np.array([1.0, 0.5, 0.2, 0.0])
#: ... and per truncation level (0 in the image, 1 partly, 2 largely outside it). The lidar sees
#: past the image border, so truncation costs less than occlusion.
TRUNCATION_FACTOR = np.array([1.0, 0.75, 0.5])
VEHICLE_MOVING = 0.5  # m/s
PEDESTRIAN_MOVING = 0.3  # m/s


def lidar_points(
    center: np.ndarray,
    size: np.ndarray,
    yaw: np.ndarray,
    occlusion: np.ndarray,
    truncation: np.ndarray,
) -> np.ndarray:
    """(M,) int64 estimated HDL-64E returns on M ground-frame boxes (sensor at the origin).

    ``center`` (M, 3), ``size`` (M, 3) w, l, h, ``yaw`` (M,), KITTI ``occlusion`` (M,) 0-3 and
    ``truncation`` (M,) 0-2 levels.
    """
    center = np.asarray(center, dtype=np.float64).reshape(-1, 3)
    size = np.asarray(size, dtype=np.float64).reshape(-1, 3)
    dist = np.maximum(np.hypot(center[:, 0], center[:, 1]), 0.5)
    low, high = LIDAR_ELEVATION
    top = np.clip(np.arctan2(center[:, 2] + size[:, 2] / 2, dist), low, high)
    bottom = np.clip(np.arctan2(center[:, 2] - size[:, 2] / 2, dist), low, high)
    box7 = np.concatenate([center, size, np.reshape(yaw, (-1, 1))], axis=1)
    corners = corners_bev(box7)  # (M, 4, 2)
    azimuth = np.arctan2(corners[..., 1], corners[..., 0])
    rel = wrap_angle(azimuth - np.arctan2(center[:, 1], center[:, 0])[:, None])
    width = np.clip(rel.max(axis=1) - rel.min(axis=1), 0.0, np.pi)
    visible = OCCLUSION_FACTOR[np.asarray(occlusion)] * TRUNCATION_FACTOR[np.asarray(truncation)]
    pts = (top - bottom) / LIDAR_VERTICAL_RES * (width / LIDAR_HORIZONTAL_RES) * visible
    return np.floor(pts).astype(np.int64)


def key_frame_velocity(xy: np.ndarray, present: np.ndarray, dt: float) -> np.ndarray:
    """(N, T, 2) m/s finite differences of positions ``xy`` (N, T, 2) where ``present`` (N, T).

    Central where both neighbouring key frames are present, one-sided where one is, else 0.
    """
    fwd = np.zeros_like(xy)
    fwd[:, :-1] = (xy[:, 1:] - xy[:, :-1]) / dt
    has_next = np.zeros_like(present)
    has_next[:, :-1] = present[:, :-1] & present[:, 1:]
    bwd = np.zeros_like(xy)
    bwd[:, 1:] = fwd[:, :-1]
    has_prev = np.zeros_like(present)
    has_prev[:, 1:] = has_next[:, :-1]
    vel = np.where(has_next[..., None], fwd, 0.0) + np.where(has_prev[..., None], bwd, 0.0)
    both = has_next & has_prev
    vel[both] /= 2.0
    vel[~present] = 0.0
    return vel


def _bad_rows(path: Path, rows: np.ndarray, message: str) -> None:
    """Raise InputError naming the first of the (0-based) data ``rows``, if any."""
    if len(rows):
        raise InputError(f"{path}: data row {int(np.min(rows)) + 1}: {message}")


def read_sequence_labels(path: str | os.PathLike[str], n_frames: int) -> KittiObjects:
    """The rows of a ``label_02`` file that the benchmark keeps (types of :data:`LABEL_CATEGORY`).

    Raises InputError (file and data row) for an unknown type, a frame beyond ``n_frames``, a
    kept row without a track id, occlusion outside 0-3, truncation outside {0, 1, 2}, a
    non-positive size, a (frame, track id) pair twice, or a track of two categories.
    """
    path = Path(path)
    objects = read_labels(path)
    known = np.isin(objects.obj_type, [*LABEL_CATEGORY, *DROPPED_TYPES])
    _bad_rows(path, np.flatnonzero(~known), "unknown type")
    beyond = np.flatnonzero(objects.frame >= n_frames)
    _bad_rows(path, beyond, f"frame beyond the seqmap's {n_frames} frames")
    rows = np.flatnonzero(np.isin(objects.obj_type, list(LABEL_CATEGORY)))
    kept = objects.take(rows)
    checks = (
        (kept.track_id < 0, "track id must be >= 0"),
        (~np.isin(kept.occluded, [0, 1, 2, 3]), "occlusion must be 0, 1, 2 or 3"),
        (~np.isin(kept.truncated, [0.0, 1.0, 2.0]), "truncation must be 0, 1 or 2"),
        ((kept.dimensions <= 0).any(axis=1), "dimensions must be positive"),
    )
    for bad, message in checks:
        _bad_rows(path, rows[bad], message)
    key = kept.frame * (int(kept.track_id.max(initial=0)) + 1) + kept.track_id
    repeated = np.ones(len(kept), dtype=bool)
    repeated[np.unique(key, return_index=True)[1]] = False
    _bad_rows(path, rows[repeated], "(frame, track id) repeats")
    category = np.array([LABEL_CATEGORY[t] for t in kept.obj_type])
    for track in np.unique(kept.track_id):
        cats = np.unique(category[kept.track_id == track])
        if len(cats) > 1:
            raise InputError(f"{path}: track {track} has types of categories {', '.join(cats)}")
    return kept


def labels_to_truth(
    labels: dict[str, KittiObjects],
    layout: SceneLayout,
    poses: dict[str, np.ndarray] | None = None,
) -> tuple[WorldTruth, np.ndarray]:
    """Dense ground truth of the layout's scenes from kept label rows per sequence.

    ``poses``: per sequence the (frames, 3) ego poses ``[x, y, yaw]`` that carry each frame's
    camera coordinates into the world frame (None: the camera frame of every sample is its
    world). Returns the :class:`WorldTruth` (``z`` per instance: its mean centre height) and
    the (N, T) centre heights per key frame, which
    :func:`~easypoly.sim.writer.write_dataroot` writes. An instance is a (scene,
    KITTI track id); its size is its first row's (KITTI gives one size per track).
    """
    S, T = len(layout.names), layout.max_samples
    ego = np.zeros((S, T, 3))
    parts = []
    for seq in dict.fromkeys(layout.sequence):
        if poses is not None:
            for sc in layout.scenes_of(seq).tolist():
                ego[sc, : layout.samples[sc]] = poses[seq][layout.frames(sc)]
        on_key, scene, frame = layout.locate(seq, labels[seq].frame)
        objects = labels[seq].take(on_key)
        center, size, yaw = camera_to_ground(
            objects.location, objects.dimensions, objects.rotation_y
        )
        points = lidar_points(
            center, size, yaw, objects.occluded, objects.truncated.astype(np.int64)
        )
        if poses is not None:
            center[:, :2], yaw = to_world(poses[seq][objects.frame], center[:, :2], yaw)
        parts.append(
            {
                "scene": scene,
                "frame": frame,
                "track": objects.track_id,
                "category": np.array([CAT[LABEL_CATEGORY[t]] for t in objects.obj_type], int),
                "sitting": np.isin(objects.obj_type, ["Person", "Person_sitting"]),
                "center": center,
                "size": size,
                "yaw": yaw,
                "occlusion": objects.occluded,
                "points": points,
            }
        )
    rows = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else {}
    if not rows or not len(rows["scene"]):
        raise InputError("the label files hold no Car, Van, Pedestrian, Person or Cyclist row")
    pair = np.stack([rows["scene"], rows["track"]], axis=1)
    _, first, obj = np.unique(pair, axis=0, return_index=True, return_inverse=True)
    obj = obj.reshape(-1)
    n = len(first)

    def dense(values: np.ndarray, dtype: type = np.float64) -> np.ndarray:
        """(N, T, ...) array holding the rows' ``values`` at (instance, key frame), else 0."""
        out = np.zeros((n, T, *np.shape(values)[1:]), dtype=dtype)
        out[obj, rows["frame"]] = values
        return out

    present = dense(np.ones(len(obj), bool), bool)
    xy, z, yaw = dense(rows["center"][:, :2]), dense(rows["center"][:, 2]), dense(rows["yaw"])
    occlusion = dense(rows["occlusion"], np.int8)
    points = dense(rows["points"], np.int64)
    sitting = dense(rows["sitting"], bool)
    category = rows["category"][first]
    velocity = key_frame_velocity(xy, present, layout.key_dt)
    speed = np.linalg.norm(velocity, axis=2)
    vehicle = category == CAT["vehicle.car"]
    ever_moving = ((speed > VEHICLE_MOVING) & present).any(axis=1)
    vehicle_attr = np.where(
        speed > VEHICLE_MOVING,
        ATTR["vehicle.moving"],
        np.where(ever_moving[:, None], ATTR["vehicle.stopped"], ATTR["vehicle.parked"]),
    )
    pedestrian_attr = np.where(
        sitting,
        ATTR["pedestrian.sitting_lying_down"],
        np.where(speed > PEDESTRIAN_MOVING, ATTR["pedestrian.moving"], ATTR["pedestrian.standing"]),
    )
    attribute = np.where(
        vehicle[:, None],
        vehicle_attr,
        np.where(
            (category == CAT["vehicle.bicycle"])[:, None], ATTR["cycle.with_rider"], pedestrian_attr
        ),
    )
    truth = WorldTruth(
        n_scenes=S,
        n_samples=T,
        ego_xy=ego[..., :2],
        ego_yaw=ego[..., 2],
        scene=rows["scene"][first].astype(np.int64),
        category=category.astype(np.int64),
        size=rows["size"][first],
        xy=xy,
        z=(z * present).sum(axis=1) / present.sum(axis=1),
        yaw=yaw,
        velocity=velocity,
        present=present,
        occlusion=occlusion,
        lidar_pts=points,
        radar_pts=np.zeros((n, T), dtype=np.int64),
        attribute=np.where(present, attribute, -1).astype(np.int8),
        rack=np.zeros(n, dtype=bool),
    )
    return truth, z
