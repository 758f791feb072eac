"""Scenes as the pictures take them: per-frame ground truth, tracks and ego pose from the files.

Readers: a nuScenes-format dataroot and submission (:func:`load_nuscenes_scene`), or KITTI
label / result files in the camera's ground-plane frame (:func:`load_kitti_sequence`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from easypoly.boxes import Boxes, yaw_from_quaternion
from easypoly.errors import InputError


@dataclass(frozen=True, eq=False)
class FrameBoxes:
    """N boxes of one frame seen from above.

    ``xy`` (N, 2) m centre; ``wl`` (N, 2) m width and length (length along the heading); ``yaw``
    (N,) rad; ``ids`` (N,) str track ids (instance tokens for nuScenes ground truth); ``label``
    (N,) str class names; ``score`` (N,).
    """

    xy: np.ndarray
    wl: np.ndarray
    yaw: np.ndarray
    ids: np.ndarray
    label: np.ndarray
    score: np.ndarray

    def __len__(self) -> int:
        return len(self.yaw)

    @classmethod
    def empty(cls) -> FrameBoxes:
        """No boxes."""
        return cls(
            np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=object),
            np.zeros(0, dtype=object), np.zeros(0),
        )  # fmt: skip

    @classmethod
    def from_boxes(cls, boxes: Boxes, ids: Sequence[object] | np.ndarray) -> FrameBoxes:
        """From :class:`~easypoly.boxes.Boxes` and one id per box (ids become strings)."""
        return cls(
            xy=np.ascontiguousarray(boxes.center[:, :2], dtype=np.float64),
            wl=np.ascontiguousarray(boxes.size[:, :2], dtype=np.float64),
            yaw=np.asarray(boxes.yaw, dtype=np.float64),
            ids=np.array([str(i) for i in ids], dtype=object),
            label=np.array(boxes.class_names(), dtype=object),
            score=np.asarray(boxes.score, dtype=np.float64),
        )

    def take(self, index: np.ndarray | slice) -> FrameBoxes:
        """Rows selected by an index array, boolean mask or slice."""
        return FrameBoxes(
            self.xy[index], self.wl[index], self.yaw[index], self.ids[index], self.label[index],
            self.score[index],
        )  # fmt: skip

    def select(self, classes: Sequence[str] | None = None, min_score: float = -np.inf):
        """The boxes of ``classes`` (all when None) whose score reaches ``min_score``."""
        keep = self.score >= min_score
        if classes is not None:
            keep &= np.isin(self.label.astype(str), list(classes))
        return self if keep.all() else self.take(keep)


@dataclass(frozen=True, eq=False)
class SceneFrames:
    """One scene to draw, F frames.

    ``name``; ``timestamps`` (F,) s; ``ego_xy`` (F, 2) m and ``ego_yaw`` (F,) rad, the ego pose;
    ``gt`` and ``tracks``: F :class:`FrameBoxes` each (``gt`` empty where there is no ground
    truth); ``tokens``: F frame names (sample tokens, or KITTI frame numbers); ``frame_name``:
    the coordinate frame (``global`` for nuScenes, ``camera ground plane`` for KITTI).
    """

    name: str
    timestamps: np.ndarray
    ego_xy: np.ndarray
    ego_yaw: np.ndarray
    gt: list[FrameBoxes]
    tracks: list[FrameBoxes]
    tokens: list[str]
    frame_name: str = "global"

    def __len__(self) -> int:
        return len(self.tokens)

    def select(self, classes: Sequence[str] | None = None, min_score: float = -np.inf):
        """The same scene with the tracks (and ground truth) of ``classes`` only and the tracks
        whose score reaches ``min_score``."""
        return SceneFrames(
            self.name, self.timestamps, self.ego_xy, self.ego_yaw,
            [g.select(classes) for g in self.gt],
            [t.select(classes, min_score) for t in self.tracks],
            self.tokens, self.frame_name,
        )  # fmt: skip


def scene_index(names: Sequence[str], scene: str | int) -> int:
    """The index of ``scene`` (a name, or an index into ``names``); InputError naming the
    scenes otherwise."""
    if isinstance(scene, str) and scene in names:
        return list(names).index(scene)
    try:
        index = int(scene)
    except (TypeError, ValueError):
        index = None
    if index is not None and -len(names) <= index < len(names):
        return index % len(names)
    shown = ", ".join(list(names)[:5]) + (" ..." if len(names) > 5 else "")
    raise InputError(f"no scene {scene!r}: give a name ({shown}) or an index below {len(names)}")


def load_nuscenes_scene(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    results: str | os.PathLike[str] | None,
    scene: str | int = 0,
) -> SceneFrames:
    """Scene ``scene`` (name or index) of a split: every ground-truth box (tracking classes),
    the submission ``results``' boxes (none when None) and the LIDAR_TOP ego poses."""
    from easypoly.datasets.nuscenes import load_ground_truth, load_split, read_submission

    info = load_split(dataroot, version, split)
    s = scene_index([sc.name for sc in info.scenes], scene)
    sc = info.scenes[s]
    truth = load_ground_truth(info)
    gt = [FrameBoxes.from_boxes(truth[t].boxes, truth[t].instance_tokens) for t in sc.sample_tokens]
    if results is None:
        tracks = [FrameBoxes.empty() for _ in sc.sample_tokens]
    else:
        sub = read_submission(results, info)
        names = np.array(sub.id_names, dtype=object)
        tracks = []
        for token in sc.sample_tokens:
            tb = sub.by_sample[token]
            tracks.append(FrameBoxes.from_boxes(tb.boxes, names[tb.ids]))
    return SceneFrames(
        name=sc.name,
        timestamps=np.asarray(sc.timestamps, dtype=np.float64),
        ego_xy=np.ascontiguousarray(sc.ego_translation[:, :2]),
        ego_yaw=yaw_from_quaternion(sc.ego_rotation),
        gt=gt,
        tracks=tracks,
        tokens=list(sc.sample_tokens),
    )


def _sequence_file(path: str | os.PathLike[str], sequence: str) -> Path:
    path = Path(path)
    if path.is_dir():
        path = path / f"{sequence}.txt"
    if not path.is_file():
        raise InputError(f"{path}: no such KITTI file")
    return path


def _kitti_frames(objects, n_frames: int) -> list[FrameBoxes]:
    from easypoly.datasets.kitti.frames import KITTI_TYPE_TO_CLASS, objects_to_boxes

    objects = objects.take(np.isin(objects.obj_type, list(KITTI_TYPE_TO_CLASS)))
    boxes = FrameBoxes.from_boxes(objects_to_boxes(objects), objects.track_id)
    order = np.argsort(objects.frame, kind="stable")
    bounds = np.searchsorted(objects.frame[order], np.arange(n_frames + 1))
    return [boxes.take(order[a:b]) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def load_kitti_sequence(
    results: str | os.PathLike[str] | None,
    sequence: str,
    labels: str | os.PathLike[str] | None = None,
    rate: float = 10.0,
) -> SceneFrames:
    """A KITTI tracking sequence: the result file ``results`` (a ``<sequence>.txt`` or the
    folder holding it) and optionally the ``label_02`` file or folder, converted to the tracker's
    ground-plane frame (:func:`easypoly.datasets.kitti.frames.objects_to_boxes`: x forward,
    y left; Car, Pedestrian and Cyclist rows). The camera is the ego, at the origin in every
    frame; frames are ``rate`` Hz apart."""
    from easypoly.datasets.kitti.files import KittiObjects, read_labels, read_results

    if results is None and labels is None:
        raise InputError("a KITTI sequence needs a result file, a label file or both")
    res = read_results(_sequence_file(results, sequence)) if results else KittiObjects.empty()
    lab = read_labels(_sequence_file(labels, sequence)) if labels else KittiObjects.empty()
    n_frames = int(max(res.frame.max(initial=-1), lab.frame.max(initial=-1))) + 1
    return SceneFrames(
        name=f"KITTI {sequence}",
        timestamps=np.arange(n_frames) / rate,
        ego_xy=np.zeros((n_frames, 2)),
        ego_yaw=np.zeros(n_frames),
        gt=_kitti_frames(lab, n_frames),
        tracks=_kitti_frames(res, n_frames),
        tokens=[str(f) for f in range(n_frames)],
        frame_name="camera ground plane",
    )
