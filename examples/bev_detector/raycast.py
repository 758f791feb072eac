"""Frames of a simulated world and LiDAR points ray-cast from their ground-truth boxes.

A demonstration sensor, not a LiDAR model: a spinning fan of ``beams`` rays (elevations evenly
spaced in ``elevation``, ``azimuths`` directions per turn) from the sensor at ``SENSOR`` in the
ego frame; each ray stops at the first surface it meets, a ground-truth box (a solid cuboid) or
the ground plane z = 0, within ``max_range``. Occlusion follows from the first hit.

Frames are read from the world's nuScenes tables (``sample``, ``sample_data``, ``ego_pose``,
``sample_annotation``, ``instance``, ``category``), so any nuScenes-format dataroot works. Boxes
are ``x, y, z, w, l, h, yaw`` rows (m, rad) in the ego frame (x forward, y left, z up).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Detected classes: nuScenes detection name -> the category names it covers.
CLASSES: dict[str, tuple[str, ...]] = {
    "car": ("vehicle.car",),
    "pedestrian": ("human.pedestrian.adult", "human.pedestrian.child"),
}
CLASS_NAMES: tuple[str, ...] = tuple(CLASSES)
SENSOR = (0.94, 0.0, 1.84)  # m, the sim's LIDAR_TOP mount in the ego frame


@dataclass(frozen=True)
class Frame:
    """One key frame: ``boxes`` (M, 7) in the ego frame, ``labels`` (M,) indices into
    :data:`CLASS_NAMES`, ``tokens`` their M annotation tokens; ``ego_xy`` (2,) m and ``ego_yaw``
    rad: the ego pose in the world."""

    sample_token: str
    scene_token: str
    boxes: np.ndarray
    labels: np.ndarray
    tokens: tuple[str, ...]
    ego_xy: np.ndarray
    ego_yaw: float


def quaternion_yaw(q) -> float:
    """Yaw (rad) of a nuScenes ``w, x, y, z`` rotation about +z."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_quaternion(yaw: float) -> list[float]:
    """nuScenes ``w, x, y, z`` quaternion of a rotation by ``yaw`` (rad) about +z."""
    return [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]


def load_frames(dataroot: str | Path, version: str) -> list[Frame]:
    """Every key frame of the dataroot, in scene then time order, with its :data:`CLASSES`
    ground truth moved into the ego frame."""
    tables = Path(dataroot) / version

    def table(name: str) -> list[dict]:
        return json.loads((tables / f"{name}.json").read_text())

    category = {c["token"]: c["name"] for c in table("category")}
    label_of = {cat: i for i, cats in enumerate(CLASSES.values()) for cat in cats}
    instance_label = {
        i["token"]: label_of.get(category[i["category_token"]], -1) for i in table("instance")
    }
    poses = {p["token"]: p for p in table("ego_pose")}
    pose_of = {d["sample_token"]: poses[d["ego_pose_token"]] for d in table("sample_data")}
    annotations: dict[str, list[dict]] = {}
    for a in table("sample_annotation"):
        annotations.setdefault(a["sample_token"], []).append(a)
    frames = []
    for s in sorted(table("sample"), key=lambda s: (s["scene_token"], s["timestamp"])):
        pose = pose_of[s["token"]]
        ego_xy = np.asarray(pose["translation"][:2], dtype=np.float64)
        ego_yaw = quaternion_yaw(pose["rotation"])
        rows, labels, tokens = [], [], []
        for a in annotations.get(s["token"], []):
            label = instance_label[a["instance_token"]]
            if label < 0:
                continue
            x, y, z = a["translation"]
            rows.append([x, y, z, *a["size"], quaternion_yaw(a["rotation"])])
            labels.append(label)
            tokens.append(a["token"])
        boxes = np.asarray(rows, dtype=np.float64).reshape(-1, 7)
        boxes = to_ego(boxes, ego_xy, ego_yaw)
        frames.append(
            Frame(
                s["token"],
                s["scene_token"],
                boxes,
                np.asarray(labels, np.int64),
                tuple(tokens),
                ego_xy,
                ego_yaw,
            )
        )
    return frames


def _rotate(xy: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return xy @ np.array([[c, s], [-s, c]])


def to_ego(boxes: np.ndarray, ego_xy: np.ndarray, ego_yaw: float) -> np.ndarray:
    """(M, 7) world-frame boxes -> the ego frame of pose ``ego_xy`` (2,), ``ego_yaw``."""
    out = boxes.copy()
    out[:, :2] = _rotate(boxes[:, :2] - ego_xy, -ego_yaw)
    out[:, 6] = boxes[:, 6] - ego_yaw
    return out


def to_world(boxes: np.ndarray, ego_xy: np.ndarray, ego_yaw: float) -> np.ndarray:
    """(M, 7) ego-frame boxes -> the world frame (the inverse of :func:`to_ego`)."""
    out = boxes.copy()
    out[:, :2] = _rotate(boxes[:, :2], ego_yaw) + ego_xy
    out[:, 6] = boxes[:, 6] + ego_yaw
    return out


def ray_directions(beams: int = 20, azimuths: int = 600, elevation=(-20.0, 4.0)) -> np.ndarray:
    """(beams * azimuths, 3) unit ray directions; ``elevation`` (deg) bottom and top beam."""
    el = np.radians(np.linspace(elevation[0], elevation[1], beams))[:, None]
    az = np.linspace(-np.pi, np.pi, azimuths, endpoint=False)[None, :]
    dirs = np.stack(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el) * np.ones_like(az)], -1
    )
    return dirs.reshape(-1, 3)


def raycast(
    boxes: np.ndarray,
    directions: np.ndarray | None = None,
    max_range: float = 60.0,
    noise: float = 0.02,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast the (M, 7) ego-frame ``boxes`` and the ground from :data:`SENSOR`.

    Returns ``points`` (P, 3) float32 ego-frame hits (m; ``noise``: range noise sd, m) and
    ``hits`` (M,) int: the points on each box.
    """
    dirs = ray_directions() if directions is None else directions
    origin = np.asarray(SENSOR)
    t = np.full(len(dirs), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        down = dirs[:, 2] < 0
        t[down] = -origin[2] / dirs[down, 2]
    owner = np.full(len(dirs), -1)
    near = np.hypot(*(boxes[:, :2] - origin[:2]).T) < max_range + 0.5 * np.hypot(*boxes[:, 3:5].T)
    idx = np.flatnonzero(near)
    if idx.size:
        b = boxes[idx]
        c, s = np.cos(b[:, 6]), np.sin(b[:, 6])
        rel = origin[None, :] - b[:, :3]  # (K, 3)
        o = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], 1)
        d = np.stack(
            [
                dirs[:, None, 0] * c + dirs[:, None, 1] * s,
                -dirs[:, None, 0] * s + dirs[:, None, 1] * c,
                np.broadcast_to(dirs[:, None, 2], (len(dirs), len(idx))),
            ],
            -1,
        )  # (R, K, 3) in each box's frame: x along the heading (length), y the width
        half = 0.5 * b[:, [4, 3, 5]]
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half - o) / d
            t2 = (half - o) / d
        near_t = np.nanmax(np.minimum(t1, t2), -1)
        far_t = np.nanmin(np.maximum(t1, t2), -1)
        hit = (far_t >= near_t) & (near_t > 0)
        box_t = np.where(hit, near_t, np.inf)
        first = box_t.argmin(1)
        best = box_t[np.arange(len(dirs)), first]
        closer = best < t
        t[closer] = best[closer]
        owner[closer] = idx[first[closer]]
    keep = t < max_range
    rng = np.random.default_rng(0) if rng is None else rng
    rng_t = t[keep] + noise * rng.standard_normal(int(keep.sum()))
    points = origin + dirs[keep] * rng_t[:, None]
    hits = np.bincount(owner[keep][owner[keep] >= 0], minlength=len(boxes))
    return points.astype(np.float32), hits
