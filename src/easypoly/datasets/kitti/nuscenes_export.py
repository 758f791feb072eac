"""KITTI tracking as a nuScenes-format benchmark: a devkit dataroot plus detection files per level.

Real KITTI trajectories for the nuScenes path (``easypoly track`` / ``eval`` / ``eval --official``).

By module (``datasets/kitti/``): ``nuscenes_layout`` (scenes and key frames),
``nuscenes_truth`` (labels -> ground truth), ``nuscenes_detections`` (the ``clean`` level),
``nuscenes_levels`` (``hard`` and ``model``); this one writes the dataroot and detection files.

* **Frame.** Boxes start in the KITTI rectified camera frame converted by
  :func:`~easypoly.datasets.kitti.frames.camera_to_ground` (x forward, y left, z up, origin at
  the camera; exact). KITTI has no ego-motion data here, so with ``ego_motion="labels"``
  (default) each sequence's ego poses are estimated from its own labels
  (:func:`~easypoly.datasets.kitti.ego_motion.estimate_ego_poses`) and ground truth and
  detections are moved into that world frame by the same poses; with ``"none"`` every ego pose
  is the origin, and velocities are relative to the moving camera. Either way the devkit's class
  range (50 m car, 40 m pedestrian and bicycle) is the BEV distance from the camera.
* **Key frames and scenes.** Key frames are every ``10 / rate``-th KITTI frame (2 Hz: frames 0, 5,
  10, ... at 0.5 s; 10 Hz: every frame at 0.1 s), from frame ``phase`` (2 Hz, phase 2: frames 2,
  7, 12, ...). Each sequence is cut into consecutive scenes of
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

* ``clean``: PointRCNN at the key frames, scores through the sigmoid, a detector-like velocity
  (``velocity="truth"``, :func:`~.nuscenes_detections.add_velocity`; ``"none"``: 0);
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

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from easypoly.datasets.kitti.ego_motion import estimate_ego_poses
from easypoly.datasets.kitti.files import read_labels, read_seqmap
from easypoly.datasets.kitti.nuscenes_detections import add_velocity, read_clean_detections
from easypoly.datasets.kitti.nuscenes_layout import scene_layout
from easypoly.datasets.kitti.nuscenes_levels import HARD, model_detections, perturb_detections
from easypoly.datasets.kitti.nuscenes_truth import labels_to_truth, read_sequence_labels
from easypoly.errors import InputError
from easypoly.sim.truth import CATEGORIES

VERSION = "v1.0-kitti"
LEVELS: tuple[str, ...] = ("clean", "hard", "model")
BENCHMARK_CLASSES: tuple[str, ...] = ("bicycle", "car", "pedestrian")
TOKEN_SEED = 0  # the tables' tokens do not depend on the seed: one dataroot serves every seed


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


def export_benchmark(
    labels_dir: str | os.PathLike[str],
    seqmap_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    detections_dir: str | os.PathLike[str] | None = None,
    rate: int = 2,
    phase: int = 0,
    scene_samples: int = 40,
    levels: tuple[str, ...] = LEVELS,
    seed: int = 0,
    version: str = VERSION,
    split: str | None = None,
    ego_motion: str = "labels",
    velocity: str = "truth",
) -> ExportSummary:
    """Write the seqmap's dataroot under ``out`` and ``out/detections_<level>.json`` files.

    ``phase``: the KITTI frame of each sequence's first key frame (0 to ``10 / rate - 1``; the
    other phases give more draws of the same trajectories at the same rate).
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
    layout = scene_layout(seqmap, rate, scene_samples, phase)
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
            "phase": phase,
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
