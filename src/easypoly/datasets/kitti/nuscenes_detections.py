"""The clean level: PointRCNN detections read, matched to the truth, given a velocity."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from easypoly.association.matchers import greedy
from easypoly.boxes import wrap_angle
from easypoly.datasets.kitti.detection_files import read_detection_dir
from easypoly.datasets.kitti.ego_motion import to_world
from easypoly.datasets.kitti.files import KittiObjects
from easypoly.datasets.kitti.frames import camera_to_ground
from easypoly.datasets.kitti.nuscenes_layout import SceneLayout
from easypoly.errors import InputError
from easypoly.sim.detector import DETECTION_NAMES, SimDetections
from easypoly.sim.truth import CATEGORIES, WorldTruth

#: PointRCNN type -> nuScenes detection class.
DETECTION_CLASS: dict[str, str] = {"Car": "car", "Pedestrian": "pedestrian", "Cyclist": "bicycle"}
MATCH_DISTANCE = 2.0  # m, BEV centre distance at which a detection is a true box (nuScenes TP)
#: m/s: sd of a true box's velocity error, a + b * range (m), from the centerpoint detector model
VELOCITY_SIGMA = (0.2, 0.003)
FALSE_VELOCITY_SIGMA = 0.5  # m/s: sd of a false box's velocity about 0


def detection_arrays(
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


def take_detections(dets: SimDetections, index: np.ndarray) -> SimDetections:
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


def ego_range(dets: SimDetections, truth: WorldTruth) -> np.ndarray:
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
    sigma = np.where(true, a + b * ego_range(dets, truth), FALSE_VELOCITY_SIGMA) * noise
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
    T = layout.max_samples
    parts = []
    for seq in dict.fromkeys(layout.sequence):
        objects = read_detection_dir(root, seq, score="sigmoid")
        if len(objects) and objects.frame.max() >= n_frames[seq]:
            raise InputError(
                f"{Path(root)}/*/{seq}.txt: detection frame {objects.frame.max()} beyond the "
                f"seqmap's {n_frames[seq]} frames"
            )
        on_key, scene, frame = layout.locate(seq, objects.frame)
        objects = objects.take(on_key)
        unlabelled = (
            unlabelled_detections(objects, labels[seq])
            if labels is not None
            else np.zeros(len(objects), dtype=bool)
        )
        center, size, yaw = camera_to_ground(
            objects.location, objects.dimensions, objects.rotation_y
        )
        if poses is not None:
            center[:, :2], yaw = to_world(poses[seq][objects.frame], center[:, :2], yaw)
        p = np.clip(objects.score, 1e-15, 1.0 - 1e-15)
        parts.append(
            (
                scene * T + frame,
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
    dets = detection_arrays(
        sample, center, size, yaw, logit, label, np.full(m, -1), np.zeros(m, bool), score
    )
    dets = dataclasses.replace(dets, truth=match_truth(dets, truth))
    # as KITTI's evaluation: a detection of an unlabelled object is ignored unless it is a TP
    unlabelled = unlabelled[np.argsort(sample, kind="stable")]
    return take_detections(dets, ~(unlabelled & (dets.truth < 0)))
