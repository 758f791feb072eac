"""KITTI tracking as a nuScenes-format benchmark: a devkit dataroot plus detection files per level.

Real KITTI trajectories for the nuScenes path (``easypoly track`` / ``eval`` / ``eval --official``).

* **Frame.** Each sample's "global" frame is the KITTI rectified camera frame converted by
  :func:`~easypoly.datasets.kitti.frames.camera_to_ground` (x forward, y left, z up, origin at
  the camera; exact). Every ego pose is the origin with identity rotation (KITTI has no
  ego-motion data here), so the devkit's class range (50 m car, 40 m pedestrian and bicycle) is
  the BEV distance from the camera, and velocities are relative to the moving camera.
* **Key frames and scenes.** Key frames are every ``10 / rate``-th KITTI frame (2 Hz: frames 0, 5,
  10, ... at 0.5 s; 10 Hz: every frame at 0.1 s). Each sequence is cut into consecutive scenes of
  ``scene_samples`` key frames; a last chunk shorter than a quarter of that (fewer than 10 of
  40) joins the previous scene (:func:`scene_chunks`), a sequence shorter than that is one scene.
  Scenes are named ``kitti-<sequence>-<chunk>``; instances are per scene (a KITTI track id cut
  by a scene boundary becomes two instances).
* **Classes** (:data:`LABEL_CATEGORY`): ``Car`` and ``Van`` -> ``vehicle.car`` (nuScenes' car
  includes vans); ``Pedestrian`` and ``Person_sitting`` (spelt ``Person`` in these label files)
  -> ``human.pedestrian.adult``; ``Cyclist`` -> ``vehicle.bicycle`` with ``cycle.with_rider``.
  ``Truck``, ``Tram``, ``Misc`` (no detection class) and ``DontCare`` (image-region ignores) are
  dropped. Attributes: vehicles ``vehicle.moving`` above 0.5 m/s, ``vehicle.stopped`` when the
  instance moves at another key frame, else ``vehicle.parked``; pedestrians
  ``pedestrian.moving`` above 0.3 m/s, else ``pedestrian.standing`` (sitting people
  ``pedestrian.sitting_lying_down``); speeds are relative to the camera.
* **Points** (:func:`lidar_points`): the devkit drops ground truth without lidar or radar points,
  so ``num_lidar_pts`` estimates the returns of the KITTI Velodyne HDL-64E: (angular height /
  0.4 deg) x (angular width seen from the camera / 0.08 deg), the angular height clipped to the
  sensor's vertical field of view (-24.8 to +2 deg), times :data:`OCCLUSION_FACTOR` of the
  occlusion level and :data:`TRUNCATION_FACTOR` of the truncation level, rounded down.
  Occlusion 3 ("unknown": mostly hidden boxes annotated through occlusion) gives 0 points, so
  those boxes are filtered. ``num_radar_pts`` is 0; ``visibility`` is 4 - occlusion.
* **Velocity**: finite differences of the key-frame positions of an instance (central where
  both neighbours exist, one-sided at its ends, 0 for a single frame), m/s.

Detection levels (one file ``detections_<level>.json`` each, covering every sample):

* ``clean``: PointRCNN at the key frames, scores through the sigmoid, velocity 0;
* ``hard``: ``clean`` perturbed by :data:`HARD` (:func:`perturb_detections`): localisation noise
  growing with range, runs of missed true boxes (detections within 2 m of a ground-truth box of
  their class, :func:`match_truth`), near-duplicates, persistent low-score clutter near objects
  and anywhere in the camera's field of view, score noise in logit space;
* ``model``: the simulated detector (``centerpoint`` profile) on the converted ground truth
  (:func:`model_detections`), which supplies every field it reads: ego at the origin, KITTI
  occlusion levels (3: never detected), the point estimate, no radar points, no bike racks.

Units: metres, radians, seconds, m/s.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from easypoly.association.matchers import greedy
from easypoly.boxes import wrap_angle
from easypoly.datasets.kitti.ego_motion import estimate_ego_poses, to_world
from easypoly.datasets.kitti.files import KittiObjects, read_detection_dir, read_labels, read_seqmap
from easypoly.datasets.kitti.frames import camera_to_ground
from easypoly.errors import InputError
from easypoly.geometry.corners import corners_bev
from easypoly.sim.detector import DETECTION_NAMES, SimDetections
from easypoly.sim.truth import ATTR, CAT, CATEGORIES, WorldTruth

VERSION = "v1.0-kitti"
LEVELS: tuple[str, ...] = ("clean", "hard", "model")
KITTI_HZ = 10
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
#: PointRCNN type -> nuScenes detection class.
DETECTION_CLASS: dict[str, str] = {"Car": "car", "Pedestrian": "pedestrian", "Cyclist": "bicycle"}
BENCHMARK_CLASSES: tuple[str, ...] = ("bicycle", "car", "pedestrian")

LIDAR_VERTICAL_RES = np.radians(0.4)
LIDAR_HORIZONTAL_RES = np.radians(0.08)
LIDAR_ELEVATION = (np.radians(-24.8), np.radians(2.0))  # vertical field of view
#: Share of the returns kept per KITTI occlusion level (0 visible, 1 partly, 2 largely, 3 unknown).
OCCLUSION_FACTOR = np.array([1.0, 0.5, 0.2, 0.0])
#: ... and per truncation level (0 in the image, 1 partly, 2 largely outside it). The lidar sees
#: past the image border, so truncation costs less than occlusion.
TRUNCATION_FACTOR = np.array([1.0, 0.75, 0.5])
#: Half the horizontal field of view of the KITTI colour camera (621 px of f = 721.5 px).
CAMERA_HALF_FOV = float(np.arctan2(621.0, 721.5))
CAMERA_HEIGHT = 1.65  # m, camera above the road: the road is at z = -1.65
MATCH_DISTANCE = 2.0  # m, BEV centre distance at which a detection is a true box (nuScenes TP)
#: m/s: sd of a true box's velocity error, a + b * range (m), from the centerpoint detector model
VELOCITY_SIGMA = (0.2, 0.003)
FALSE_VELOCITY_SIGMA = 0.5  # m/s: sd of a false box's velocity about 0
VEHICLE_MOVING = 0.5  # m/s
PEDESTRIAN_MOVING = 0.3  # m/s
TOKEN_SEED = 0  # the tables' tokens do not depend on the seed: one dataroot serves every seed


@dataclass(frozen=True)
class HardClassParams:
    """Perturbation of one detection class for the ``hard`` level (defaults: shared values).

    Sigmas and the miss rate ``(a, b)`` are ``a + b * range / 50 m``; rates are per box or per
    key frame; logits are those of the scores (``score = sigmoid(logit)``).
    """

    miss: tuple[float, float]  # P(a detected true box is dropped)
    sigma_along: tuple[float, float]  # m, centre noise along the box heading
    sigma_across: tuple[float, float]  # m, centre noise across it
    size_log_sigma: float  # sd of the log-size noise, each of w, l, h
    yaw_sigma: float  # rad
    dup_offset: float  # m, rms BEV offset of a near-duplicate from its box
    clutter_per_sample: float  # mean ghosts per key frame (Poisson births, geometric lives)
    clutter_near: float  # share of ghosts born 1-4 m from a true object (else anywhere in view)
    miss_persistence: float = 0.6  # P(dropped | dropped at the previous key frame): runs
    dup_rate: float = 0.12  # P(a kept true box gets a near-duplicate)
    dup_logit_drop: tuple[float, float] = (2.0, 0.7)  # mean, sd: duplicate below its box
    clutter_persistence: float = 0.6  # P(a ghost lives on to the next key frame)
    clutter_logit: tuple[float, float] = (-1.0, 1.0)  # mean, sd per ghost (+ 0.3 per frame)


@dataclass(frozen=True)
class HardParams:
    """The ``hard`` level: per-class :class:`HardClassParams` and the score noise of all boxes."""

    classes: dict[str, HardClassParams]
    score_logit_sd: float  # sd of the logit noise added to every kept clean box


#: Calibrated on the train split only, at 2 Hz (rates are per key frame, so 10 Hz is harsher):
#: ``fastpoly``'s AMOTA on ``hard`` is 0.102 below ``clean`` on average over seeds 0-15 (sd
#: 0.036; seed 0: 0.071), the gap between easy and hard detections of the benchmark it mimics.
HARD = HardParams(
    classes={
        "car": HardClassParams(
            miss=(0.08, 0.12),
            sigma_along=(0.20, 0.50),
            sigma_across=(0.12, 0.22),
            size_log_sigma=0.06,
            yaw_sigma=0.08,
            dup_offset=0.6,
            clutter_per_sample=3.0,
            clutter_near=0.4,
        ),
        "pedestrian": HardClassParams(
            miss=(0.09, 0.12),
            sigma_along=(0.12, 0.22),
            sigma_across=(0.12, 0.22),
            size_log_sigma=0.08,
            yaw_sigma=0.3,
            dup_offset=0.4,
            clutter_per_sample=2.0,
            clutter_near=0.5,
        ),
        "bicycle": HardClassParams(
            miss=(0.09, 0.12),
            sigma_along=(0.18, 0.38),
            sigma_across=(0.12, 0.22),
            size_log_sigma=0.08,
            yaw_sigma=0.15,
            dup_offset=0.5,
            clutter_per_sample=0.6,
            clutter_near=0.5,
        ),
    },
    score_logit_sd=1.0,
)


@dataclass(frozen=True)
class SceneLayout:
    """The KITTI frames behind the key frames of S scenes.

    ``names`` (S,) ``kitti-<sequence>-<chunk>``; ``sequence`` (S,) KITTI sequence names;
    ``first_frame`` (S,) KITTI frame of key frame 0; ``samples`` (S,) key frames per scene;
    ``step`` KITTI frames between key frames (5 at 2 Hz, 1 at 10 Hz).
    """

    names: tuple[str, ...]
    sequence: tuple[str, ...]
    first_frame: np.ndarray
    samples: np.ndarray
    step: int

    @property
    def key_dt(self) -> float:
        """Seconds between key frames."""
        return self.step / KITTI_HZ

    @property
    def max_samples(self) -> int:
        """T: key frames of the longest scene (the dense arrays' time axis)."""
        return int(self.samples.max())

    def frames(self, scene: int) -> np.ndarray:
        """(samples[scene],) KITTI frames of the key frames of ``scene``."""
        return self.first_frame[scene] + self.step * np.arange(self.samples[scene])


@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export_benchmark` wrote.

    ``boxes`` per benchmark class: annotations written; ``no_points`` / ``beyond_range``: the
    fractions of them the devkit filters for having no points / lying beyond the class range;
    ``detections``: level -> (file, number of boxes).
    """

    dataroot: Path
    version: str
    split: str
    scenes: int
    samples: int
    boxes: dict[str, int]
    no_points: dict[str, float]
    beyond_range: dict[str, float]
    detections: dict[str, tuple[Path, int]]


def scene_chunks(n_keys: int, scene_samples: int) -> list[tuple[int, int]]:
    """(first key frame, key frames) of the scenes cut from a sequence of ``n_keys`` key frames.

    Consecutive chunks of ``scene_samples``; a last chunk shorter than ``scene_samples / 4``
    joins the previous scene (so scenes hold fewer than ``1.25 * scene_samples`` key frames).
    """
    starts = list(range(0, n_keys, scene_samples))
    if len(starts) > 1 and n_keys - starts[-1] < scene_samples / 4:
        starts.pop()
    return [(a, b - a) for a, b in zip(starts, [*starts[1:], n_keys], strict=True)]


def scene_layout(
    seqmap: list[tuple[str, int]], rate: int = 2, scene_samples: int = 40
) -> SceneLayout:
    """The scenes of the sequences of ``seqmap`` [(sequence, frames)] at ``rate`` key frames/s."""
    if rate < 1 or KITTI_HZ % rate:
        raise InputError(f"rate must divide {KITTI_HZ} (1, 2, 5 or 10 Hz), got {rate}")
    if scene_samples < 2:
        raise InputError(f"scene_samples must be at least 2, got {scene_samples}")
    step = KITTI_HZ // rate
    names, sequence, first, samples = [], [], [], []
    for seq, n_frames in seqmap:
        if n_frames < 1:
            raise InputError(f"seqmap: sequence {seq} has {n_frames} frames")
        for chunk, (start, count) in enumerate(scene_chunks(-(-n_frames // step), scene_samples)):
            names.append(f"kitti-{seq}-{chunk:02d}")
            sequence.append(seq)
            first.append(start * step)
            samples.append(count)
    return SceneLayout(
        names=tuple(names),
        sequence=tuple(sequence),
        first_frame=np.array(first, dtype=np.int64),
        samples=np.array(samples, dtype=np.int64),
        step=step,
    )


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
    S, T, step = len(layout.names), layout.max_samples, layout.step
    ego = np.zeros((S, T, 3))
    parts = []
    for seq in dict.fromkeys(layout.sequence):
        scenes = np.flatnonzero(np.array(layout.sequence) == seq)
        if poses is not None:
            for sc in scenes.tolist():
                ego[sc, : layout.samples[sc]] = poses[seq][layout.frames(sc)]
        objects = labels[seq]
        on_key = objects.frame % step == 0
        objects = objects.take(on_key)
        key = objects.frame // step
        chunk = np.searchsorted(layout.first_frame[scenes] // step, key, side="right") - 1
        scene = scenes[chunk]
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
                "frame": key - layout.first_frame[scene] // step,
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


def _detection_arrays(
    sample: np.ndarray,
    center: np.ndarray,
    size: np.ndarray,
    yaw: np.ndarray,
    logit: np.ndarray,
    label: np.ndarray,
    truth: np.ndarray,
    duplicate: np.ndarray,
    score: np.ndarray | None = None,
) -> SimDetections:
    """SimDetections of M boxes with velocity 0 and no attribute, sorted by sample (stable).

    ``score`` defaults to ``sigmoid(logit)``.
    """
    order = np.argsort(sample, kind="stable")
    m = len(sample)
    logit = np.asarray(logit, dtype=np.float64)[order]
    score = 1.0 / (1.0 + np.exp(-logit)) if score is None else np.asarray(score)[order]
    return SimDetections(
        sample=np.asarray(sample, dtype=np.int64)[order],
        center=np.asarray(center, dtype=np.float64).reshape(-1, 3)[order],
        size=np.asarray(size, dtype=np.float64).reshape(-1, 3)[order],
        yaw=wrap_angle(np.asarray(yaw)[order]).reshape(-1),
        velocity=np.zeros((m, 2)),
        logit=logit,
        score=score,
        label=np.asarray(label, dtype=np.int64)[order],
        attribute=np.full(m, -1, dtype=np.int64),
        truth=np.asarray(truth, dtype=np.int64)[order],
        duplicate=np.asarray(duplicate, dtype=bool)[order],
    )


def _take_detections(dets: SimDetections, index: np.ndarray) -> SimDetections:
    """The boxes of ``dets`` selected by a boolean mask or integer index."""
    return SimDetections(*(getattr(dets, f.name)[index] for f in dataclasses.fields(dets)))


def match_truth(dets: SimDetections, truth: WorldTruth) -> np.ndarray:
    """(M,) object index of the true box each detection covers, -1 for none.

    Per sample and class, greedy pairing by BEV centre distance up to :data:`MATCH_DISTANCE`;
    ``dets`` are sorted by sample.
    """
    T = truth.n_samples
    det_class = np.array([c[1] or "" for c in CATEGORIES])[truth.category]
    gt_label = np.array([DETECTION_NAMES.index(c) if c else -1 for c in det_class])
    obj, frame = np.nonzero(truth.present)
    gt_sample = truth.scene[obj] * T + frame
    order = np.argsort(gt_sample, kind="stable")
    obj, gt_sample = obj[order], gt_sample[order]
    out = np.full(len(dets.sample), -1, dtype=np.int64)
    for s in np.unique(dets.sample):
        d = np.arange(*np.searchsorted(dets.sample, [s, s + 1]))
        g = obj[slice(*np.searchsorted(gt_sample, [s, s + 1]))]
        if not len(g):
            continue
        gxy = truth.xy[g, s % T]
        cost = np.linalg.norm(dets.center[d, None, :2] - gxy[None], axis=2)
        cost[dets.label[d, None] != gt_label[g][None]] = np.inf
        pairs = greedy(cost, MATCH_DISTANCE).matches
        out[d[pairs[:, 0]]] = g[pairs[:, 1]]
    return out


def _ego_range(dets: SimDetections, truth: WorldTruth) -> np.ndarray:
    """(M,) BEV distance (m) of each detection from its sample's ego position."""
    T = truth.n_samples
    ego = truth.ego_xy[dets.sample // T, dets.sample % T]
    return np.hypot(*(dets.center[:, :2] - ego).T)


def add_velocity(
    dets: SimDetections, truth: WorldTruth, seed: int = 0, noise: float = 1.0
) -> SimDetections:
    """``dets`` with a detector-like velocity, as nuScenes detectors estimate one: a true box
    (or duplicate) gets its object's velocity plus Gaussian noise of sd ``noise`` x
    :data:`VELOCITY_SIGMA` at its range (the built-in centerpoint detector model's), a false
    box noise of sd ``noise`` x :data:`FALSE_VELOCITY_SIGMA` about 0. Deterministic in ``seed``."""
    rng = np.random.default_rng([seed, 11])
    T = truth.n_samples
    owner = dets.truth
    true = owner >= 0
    vel = np.zeros((len(owner), 2))
    vel[true] = truth.velocity[owner[true], dets.sample[true] % T]
    a, b = VELOCITY_SIGMA
    sigma = np.where(true, a + b * _ego_range(dets, truth), FALSE_VELOCITY_SIGMA) * noise
    return dataclasses.replace(dets, velocity=vel + sigma[:, None] * rng.standard_normal(vel.shape))


def unlabelled_detections(dets: KittiObjects, labels: KittiObjects) -> np.ndarray:
    """(M,) bool: detections of objects the benchmark's ground truth leaves out, as KITTI's own
    evaluation ignores them: more than half of the detection's 2D box inside a ``DontCare``
    region of its frame, or its BEV centre inside a box of a dropped type (Truck, Tram, Misc:
    real objects of no benchmark class). ``labels``: all rows of the sequence."""
    out = np.zeros(len(dets), dtype=bool)
    dont = labels.take(labels.obj_type == "DontCare")
    dropped = labels.take(np.isin(labels.obj_type, ["Truck", "Tram", "Misc"]))
    if len(dropped):
        d_center, d_size, d_yaw = camera_to_ground(
            dropped.location, dropped.dimensions, dropped.rotation_y
        )
    center, _, _ = camera_to_ground(dets.location, dets.dimensions, dets.rotation_y)
    area = np.prod(np.maximum(dets.bbox[:, 2:] - dets.bbox[:, :2], 1e-9), axis=1)
    for f in np.unique(dets.frame).tolist():
        rows = np.flatnonzero(dets.frame == f)
        regions = dont.bbox[dont.frame == f]
        if len(regions):
            lo = np.maximum(dets.bbox[rows, None, :2], regions[None, :, :2])
            hi = np.minimum(dets.bbox[rows, None, 2:], regions[None, :, 2:])
            inter = np.prod(np.clip(hi - lo, 0.0, None), axis=2)
            out[rows] |= (inter / area[rows, None] > 0.5).any(axis=1)
        boxes = np.flatnonzero(dropped.frame == f) if len(dropped) else []
        if len(boxes):
            rel = center[rows, None, :2] - d_center[None, boxes, :2]
            c, s = np.cos(d_yaw[boxes]), np.sin(d_yaw[boxes])
            along = rel[..., 0] * c + rel[..., 1] * s
            across = -rel[..., 0] * s + rel[..., 1] * c
            inside = (np.abs(along) <= d_size[None, boxes, 1] / 2) & (
                np.abs(across) <= d_size[None, boxes, 0] / 2
            )
            out[rows] |= inside.any(axis=1)
    return out


def read_clean_detections(
    root: str | os.PathLike[str],
    layout: SceneLayout,
    n_frames: dict[str, int],
    truth: WorldTruth,
    poses: dict[str, np.ndarray] | None = None,
    labels: dict[str, KittiObjects] | None = None,
) -> SimDetections:
    """PointRCNN detections at the layout's key frames in the frame of ``truth`` (the world of
    the ego ``poses``, as in :func:`labels_to_truth`), matched to ``truth``.

    ``score`` is the sigmoid of the file's logit; ``sample`` = scene * T + key frame; velocity 0
    (PointRCNN estimates none: see :func:`add_velocity`). With ``labels`` (all rows per
    sequence), detections of unlabelled objects (:func:`unlabelled_detections`) that cover no
    ground-truth box are left out.
    """
    T, step = layout.max_samples, layout.step
    parts = []
    for seq in dict.fromkeys(layout.sequence):
        objects = read_detection_dir(root, seq, score="sigmoid")
        if len(objects) and objects.frame.max() >= n_frames[seq]:
            raise InputError(
                f"{Path(root)}/*/{seq}.txt: detection frame {objects.frame.max()} beyond the "
                f"seqmap's {n_frames[seq]} frames"
            )
        objects = objects.take(objects.frame % step == 0)
        unlabelled = (
            unlabelled_detections(objects, labels[seq])
            if labels is not None
            else np.zeros(len(objects), dtype=bool)
        )
        scenes = np.flatnonzero(np.array(layout.sequence) == seq)
        key = objects.frame // step
        scene = scenes[np.searchsorted(layout.first_frame[scenes] // step, key, side="right") - 1]
        center, size, yaw = camera_to_ground(
            objects.location, objects.dimensions, objects.rotation_y
        )
        if poses is not None:
            center[:, :2], yaw = to_world(poses[seq][objects.frame], center[:, :2], yaw)
        p = np.clip(objects.score, 1e-15, 1.0 - 1e-15)
        parts.append(
            (
                scene * T + key - layout.first_frame[scene] // step,
                center,
                size,
                yaw,
                np.log(p) - np.log1p(-p),
                [DETECTION_NAMES.index(DETECTION_CLASS[t]) for t in objects.obj_type],
                objects.score,
                unlabelled,
            )
        )
    sample, center, size, yaw, logit, label, score, unlabelled = (
        np.concatenate(col) for col in zip(*parts, strict=True)
    )
    m = len(sample)
    dets = _detection_arrays(
        sample, center, size, yaw, logit, label, np.full(m, -1), np.zeros(m, bool), score
    )
    dets = dataclasses.replace(dets, truth=match_truth(dets, truth))
    # as KITTI's evaluation: a detection of an unlabelled object is ignored unless it is a TP
    unlabelled = unlabelled[np.argsort(sample, kind="stable")]
    return _take_detections(dets, ~(unlabelled & (dets.truth < 0)))


def _persistent_misses(
    rng: np.random.Generator, rate: np.ndarray, persistence: np.ndarray, valid: np.ndarray
) -> np.ndarray:
    """(N, T) misses with marginal ``rate`` (N, T) that come in runs, where ``valid`` (N, T).

    A two-state chain along T, restarted after each invalid frame: P(miss | missed before) is
    ``q = max(persistence, rate)`` (N,), P(miss | hit before) ``rate (1 - q) / (1 - rate)``.
    """
    u = rng.random(rate.shape)
    miss = np.zeros(rate.shape, dtype=bool)
    for j in range(rate.shape[1]):
        m = rate[:, j]
        q = np.maximum(persistence, m)
        p = m.copy()
        if j:
            after_hit = np.where(m < 1.0, m * (1.0 - q) / np.maximum(1.0 - m, 1e-12), 1.0)
            p = np.where(valid[:, j - 1], np.where(miss[:, j - 1], q, after_hit), m)
        miss[:, j] = valid[:, j] & (u[:, j] < p)
    return miss


def _clutter(
    rng: np.random.Generator,
    truth: WorldTruth,
    samples: np.ndarray,
    label: int,
    params: HardClassParams,
) -> dict[str, np.ndarray]:
    """Ghost boxes of one class: births per key frame, geometric lifetimes, static positions.

    A share :attr:`~HardClassParams.clutter_near` is born 1-4 m from a true object of any class
    present at the birth frame, the rest uniformly over the area of the camera's field of view
    between 2 and 50 m. Returns per-box arrays (sample, center, size, yaw, logit).
    """
    S, T = truth.n_scenes, truth.n_samples
    lam, live = params.clutter_per_sample, params.clutter_persistence
    rate = np.full((S, T), lam * (1.0 - live))
    rate[:, 0] = lam
    rate[np.arange(T)[None] >= samples[:, None]] = 0.0
    births = rng.poisson(rate)
    scene, start = np.nonzero(births)
    scene, start = np.repeat(scene, births[scene, start]), np.repeat(start, births[scene, start])
    k = len(scene)
    length = rng.geometric(1.0 - live, k) if live > 0 else np.ones(k, dtype=np.int64)
    end = np.minimum(start + length, samples[scene])
    r = np.sqrt(rng.uniform(2.0**2, 50.0**2, k))
    az = rng.uniform(-CAMERA_HALF_FOV, CAMERA_HALF_FOV, k)
    ego = np.concatenate([truth.ego_xy, truth.ego_yaw[..., None]], axis=-1)[scene, start]
    xy, _ = to_world(ego, np.stack([r * np.cos(az), r * np.sin(az)], axis=1), np.zeros(k))
    near = rng.random(k) < params.clutter_near
    for i in np.flatnonzero(near):
        objs = np.flatnonzero((truth.scene == scene[i]) & truth.present[:, start[i]])
        if len(objs):
            anchor = truth.xy[objs[rng.integers(len(objs))], start[i]]
            d, a = rng.uniform(1.0, 4.0), rng.uniform(-np.pi, np.pi)
            xy[i] = anchor + d * np.array([np.cos(a), np.sin(a)])
    category = next(i for i, c in enumerate(CATEGORIES) if c[1] == DETECTION_NAMES[label])
    size = np.array(CATEGORIES[category][2]) * np.exp(rng.normal(0.0, 0.15, (k, 3)))
    yaw = rng.uniform(-np.pi, np.pi, k)
    base = rng.normal(*params.clutter_logit, k)
    ghost = np.repeat(np.arange(k), end - start)
    frame = np.arange(len(ghost)) - np.repeat(np.cumsum(end - start) - (end - start), end - start)
    frame += start[ghost]
    m = len(ghost)
    center = np.concatenate(
        [
            xy[ghost] + rng.normal(0.0, 0.15, (m, 2)),
            (size[ghost, 2] / 2 - CAMERA_HEIGHT + rng.normal(0.0, 0.1, m))[:, None],
        ],
        axis=1,
    )
    return {
        "sample": scene[ghost] * T + frame,
        "center": center,
        "size": size[ghost],
        "yaw": yaw[ghost] + rng.normal(0.0, 0.05, m),
        "logit": base[ghost] + rng.normal(0.0, 0.3, m),
    }


def perturb_detections(
    clean: SimDetections,
    truth: WorldTruth,
    samples: np.ndarray,
    params: HardParams = HARD,
    seed: int = 0,
) -> SimDetections:
    """The ``hard`` level: ``clean`` (with ``truth`` matches) perturbed by ``params``.

    Misses drop true boxes (``clean.truth >= 0``) in runs per object; every kept box gets
    localisation noise in its own frame and logit noise; kept true boxes may get a duplicate;
    clutter is added per class. ``samples`` (S,) key frames per scene. Deterministic in ``seed``.
    Output ``truth`` is the object of a true box or duplicate, -1 for a false box.
    """
    rng = np.random.default_rng([seed, 7])
    N, T = truth.present.shape
    class_names = list(params.classes)
    lookup = np.full(len(DETECTION_NAMES), -1)
    lookup[[DETECTION_NAMES.index(n) for n in class_names]] = np.arange(len(class_names))
    box_class = lookup[clean.label]
    if (box_class < 0).any():
        raise ValueError(f"perturb_detections: params cover only {', '.join(class_names)}")

    def per_box(field: str) -> np.ndarray:
        """(M, ...) the ``field`` of each box's class parameters."""
        return np.array([getattr(params.classes[n], field) for n in class_names])[box_class]

    rng_50 = _ego_range(clean, truth) / 50.0
    is_true = clean.truth >= 0
    obj, frame = clean.truth[is_true], clean.sample[is_true] % T
    miss_ab, persist = per_box("miss"), per_box("miss_persistence")
    rate = np.zeros((N, T))
    rate[obj, frame] = np.clip(miss_ab[is_true, 0] + miss_ab[is_true, 1] * rng_50[is_true], 0, 1)
    q = np.zeros(N)
    q[obj] = persist[is_true]
    valid = np.zeros((N, T), dtype=bool)
    valid[obj, frame] = True
    missed = _persistent_misses(rng, rate, q, valid)
    keep = ~is_true
    keep[is_true] = ~missed[obj, frame]

    k = int(keep.sum())
    along, across = per_box("sigma_along")[keep], per_box("sigma_across")[keep]
    r50 = rng_50[keep]
    e_along = (along[:, 0] + along[:, 1] * r50) * rng.standard_normal(k)
    e_across = (across[:, 0] + across[:, 1] * r50) * rng.standard_normal(k)
    yaw = clean.yaw[keep]
    c, s = np.cos(yaw), np.sin(yaw)
    center = clean.center[keep].copy()
    center[:, 0] += c * e_along - s * e_across
    center[:, 1] += s * e_along + c * e_across
    size_sd = per_box("size_log_sigma")[keep]
    size = clean.size[keep] * np.exp(size_sd[:, None] * rng.standard_normal((k, 3)))
    yaw = yaw + per_box("yaw_sigma")[keep] * rng.standard_normal(k)
    logit = clean.logit[keep] + params.score_logit_sd * rng.standard_normal(k)
    label, owner = clean.label[keep], clean.truth[keep]

    dup = (owner >= 0) & (rng.random(k) < per_box("dup_rate")[keep])
    nd = int(dup.sum())
    offset = per_box("dup_offset")[keep][dup] / np.sqrt(2.0)
    drop = per_box("dup_logit_drop")[keep][dup]
    dup_center = center[dup].copy()
    dup_center[:, :2] += offset[:, None] * rng.standard_normal((nd, 2))
    parts = [
        (clean.sample[keep], center, size, yaw, logit, label, owner, np.zeros(k, bool)),
        (
            clean.sample[keep][dup],
            dup_center,
            size[dup] * np.exp(rng.normal(0.0, 0.05, (nd, 3))),
            yaw[dup] + rng.normal(0.0, 0.1, nd),
            logit[dup] - (drop[:, 0] + drop[:, 1] * rng.standard_normal(nd)),
            label[dup],
            owner[dup],
            np.ones(nd, bool),
        ),
    ]
    for name, p in params.classes.items():
        ghosts = _clutter(rng, truth, samples, DETECTION_NAMES.index(name), p)
        m = len(ghosts["sample"])
        parts.append(
            (
                *(ghosts[key] for key in ("sample", "center", "size", "yaw", "logit")),
                np.full(m, DETECTION_NAMES.index(name)),
                np.full(m, -1),
                np.zeros(m, bool),
            )
        )
    return _detection_arrays(*(np.concatenate(col) for col in zip(*parts, strict=True)))


def model_detections(
    truth: WorldTruth,
    z: np.ndarray,
    samples: np.ndarray,
    seed: int = 0,
    profile: str = "centerpoint",
) -> SimDetections:
    """The ``model`` level: the simulated detector's ``profile`` on the converted ground truth.

    The simulator's world has its road at z = 0 and a 360-degree sensor; here true boxes are
    moved to their per-frame height ``z`` (N, T), clutter down to the road at ``-CAMERA_HEIGHT``,
    and clutter outside the camera's field of view and key frames beyond a scene's ``samples``
    (S,) are dropped (the KITTI labels cover only the camera's view).
    """
    from easypoly.sim.detector import simulate_detections
    from easypoly.sim.profiles import load_profile

    T = truth.n_samples
    dets = simulate_detections(truth, load_profile(profile), seed)
    scene, frame = dets.sample // T, dets.sample % T
    is_true = dets.truth >= 0
    rel = dets.center[:, :2] - truth.ego_xy[scene, frame]
    azimuth = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - truth.ego_yaw[scene, frame])
    keep = (frame < samples[scene]) & (is_true | (np.abs(azimuth) <= CAMERA_HALF_FOV))
    center = dets.center.copy()
    owner = np.maximum(dets.truth, 0)
    center[:, 2] += np.where(is_true, z[owner, frame] - truth.z[owner], -CAMERA_HEIGHT)
    return _take_detections(dataclasses.replace(dets, center=center), keep)


def export_benchmark(
    labels_dir: str | os.PathLike[str],
    seqmap_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    detections_dir: str | os.PathLike[str] | None = None,
    rate: int = 2,
    scene_samples: int = 40,
    levels: tuple[str, ...] = LEVELS,
    seed: int = 0,
    version: str = VERSION,
    split: str | None = None,
    ego_motion: str = "labels",
    velocity: str = "truth",
) -> ExportSummary:
    """Write the seqmap's dataroot under ``out`` and ``out/detections_<level>.json`` files.

    ``split`` defaults to ``kitti_<seqmap file stem>``; ``detections_dir`` (PointRCNN folder
    with Car/ Pedestrian/ Cyclist/) is needed by ``clean`` and ``hard``. ``ego_motion``:
    ``"labels"`` puts every sequence into a world frame by ego poses estimated from its labels
    (:func:`~easypoly.datasets.kitti.ego_motion.estimate_ego_poses`), ``"none"`` keeps each
    sample in its camera frame. ``velocity``: ``"truth"`` gives the clean and hard boxes a
    detector-like velocity (:func:`add_velocity`; twice the noise on hard), ``"none"`` 0.
    """
    from easypoly.datasets.nuscenes.submission import DEFAULT_META
    from easypoly.eval.nuscenes.fast_data import CLASS_RANGE
    from easypoly.sim import PREDEFINED_SPLITS
    from easypoly.sim.writer import write_dataroot, write_detections

    seqmap_path, out = Path(seqmap_path), Path(out)
    split = split or f"kitti_{seqmap_path.stem}"
    if split in PREDEFINED_SPLITS:
        raise InputError(f"split {split!r} is one of the devkit's predefined nuScenes splits")
    if not version or "/" in version:
        raise InputError(f"invalid version {version!r}")
    unknown = sorted(set(levels) - set(LEVELS))
    if unknown or not levels:
        raise InputError(f"unknown levels {unknown}; known: {', '.join(LEVELS)}")
    if detections_dir is None and {"clean", "hard"} & set(levels):
        raise InputError("levels clean and hard need the PointRCNN detections folder")
    if ego_motion not in ("labels", "none") or velocity not in ("truth", "none"):
        raise InputError(
            f"ego_motion must be labels or none, velocity truth or none; got {ego_motion!r}, "
            f"{velocity!r}"
        )
    seqmap = read_seqmap(seqmap_path)
    n_frames = dict(seqmap)
    layout = scene_layout(seqmap, rate, scene_samples)
    labels = {seq: read_sequence_labels(Path(labels_dir) / f"{seq}.txt", n) for seq, n in seqmap}
    all_rows = {seq: read_labels(Path(labels_dir) / f"{seq}.txt") for seq, _ in seqmap}
    poses = None
    if ego_motion == "labels":
        poses = {seq: estimate_ego_poses(all_rows[seq], n) for seq, n in seqmap}
    truth, z = labels_to_truth(labels, layout, poses)
    names, tokens = write_dataroot(
        truth,
        out,
        version,
        split,
        TOKEN_SEED,
        scene_names=layout.names,
        scene_samples=layout.samples,
        key_dt=layout.key_dt,
        z=z,
        source="KITTI",
    )
    detections = {}
    clean = None
    for level in (lv for lv in LEVELS if lv in levels):
        if level == "model":
            dets = model_detections(truth, z, layout.samples, seed)
        else:
            if clean is None:
                clean = read_clean_detections(
                    detections_dir, layout, n_frames, truth, poses, all_rows
                )
            if level == "clean":
                dets = clean
            else:
                dets = perturb_detections(clean, truth, layout.samples, HARD, seed)
            if velocity == "truth":  # clean stays one file whatever the seed
                clean_level = level == "clean"
                dets = add_velocity(
                    dets, truth, 0 if clean_level else seed, 1.0 if clean_level else 2.0
                )
        export = {
            "level": level,
            "rate": rate,
            "seqmap": str(seqmap_path),
            "ego_motion": ego_motion,
            "velocity": velocity if level != "model" else "model",
        }
        if level != "clean":
            export["seed"] = seed
        meta = {**DEFAULT_META, "kitti_export": export}
        path = out / f"detections_{level}.json"
        write_detections(dets, tokens, path, meta)
        detections[level] = (path, len(dets.sample))

    obj, frame = np.nonzero(truth.present)
    det_class = np.array([c[1] or "" for c in CATEGORIES])[truth.category[obj]]
    dist = truth.range_to_ego()[obj, frame]
    pts = truth.lidar_pts[obj, frame]
    boxes, no_points, beyond = {}, {}, {}
    for name in BENCHMARK_CLASSES:
        sel = det_class == name
        boxes[name] = int(sel.sum())
        no_points[name] = float(np.mean(pts[sel] == 0)) if sel.any() else 0.0
        beyond[name] = float(np.mean(dist[sel] >= CLASS_RANGE[name])) if sel.any() else 0.0
    return ExportSummary(
        dataroot=out,
        version=version,
        split=split,
        scenes=len(names),
        samples=int(layout.samples.sum()),
        boxes=boxes,
        no_points=no_points,
        beyond_range=beyond,
        detections=detections,
    )
