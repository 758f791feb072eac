"""Ground truth and tracking results as flat arrays, prepared the way the nuScenes devkit (1.2.0)
prepares them for its tracking evaluation.

Steps (see :func:`prepare`): read the split's samples, the tracking-class annotations and the
submission; drop boxes beyond the class range from the ego pose, ground truth without lidar or
radar points and bicycles / motorcycles inside bike racks; replace each result box's score by the
mean score of its track (per scene); fill the gaps inside every track by linear interpolation with
the devkit's weight (the weight of the *right* box is ``(t_right - t) / (t_right - t_left)``, the
inverse of a proper interpolation). Boxes keep the devkit's order within a sample (file order, then
interpolated boxes in order of their track's first appearance), which decides ties in matching.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.datasets.nuscenes._json import (
    SAMPLE_TOKEN_KEY,
    check_no_lost_records,
    load_json_counting,
)
from easypoly.datasets.nuscenes.annotations import BIKE_RACK_CATEGORY, TRACKING_CATEGORIES
from easypoly.errors import InputError, InputWarning

#: Classes removed inside bike racks.
RACK_FILTERED_CLASSES = ("bicycle", "motorcycle")
#: Evaluation range (m, from the ego pose in the xy plane) of each class.
CLASS_RANGE: dict[str, float] = {
    "bicycle": 40,
    "bus": 50,
    "car": 50,
    "motorcycle": 40,
    "pedestrian": 40,
    "trailer": 50,
    "truck": 50,
}
MAX_BOXES_PER_SAMPLE = 500

_CLASS_INDEX = {name: i for i, name in enumerate(NUSCENES_TRACKING_CLASSES)}


@dataclass(frozen=True, eq=False)
class Frames:
    """The split's samples, scene by scene in time order (F samples).

    ``tokens`` F sample tokens; ``scene`` (F,) scene index; ``timestamp`` (F,) int64 microseconds;
    ``ego_xy`` (F, 2) m, the LIDAR_TOP key-frame ego position.
    """

    tokens: list[str]
    scene: np.ndarray
    timestamp: np.ndarray
    ego_xy: np.ndarray


@dataclass(frozen=True, eq=False)
class BoxTable:
    """N boxes ordered by frame, then as the devkit orders them within a frame.

    ``frame`` (N,) int64 index into :class:`Frames`; ``xy`` (N, 2) m global centre; ``label``
    (N,) int64 index into ``NUSCENES_TRACKING_CLASSES``; ``track`` (N,) int64 track index, unique
    over the split (a track never spans two scenes); ``score`` (N,) float64 (the track's mean score
    for results, -1 for ground truth).
    """

    frame: np.ndarray
    xy: np.ndarray
    label: np.ndarray
    track: np.ndarray
    score: np.ndarray

    def __len__(self) -> int:
        return len(self.frame)

    def take(self, index: np.ndarray) -> BoxTable:
        """The boxes at ``index`` (indices or a boolean mask), in that order."""
        return BoxTable(
            frame=self.frame[index],
            xy=np.ascontiguousarray(self.xy[index]),
            label=self.label[index],
            track=self.track[index],
            score=self.score[index],
        )


@dataclass(frozen=True, eq=False)
class RawBoxes:
    """Boxes as read, before filtering: arrays as in :class:`BoxTable` plus ``xyz`` (N, 3) and
    ``num_pts`` (N,) (-1 when unknown)."""

    frame: np.ndarray
    xyz: np.ndarray
    label: np.ndarray
    track: np.ndarray
    score: np.ndarray
    num_pts: np.ndarray

    def table(self, index: np.ndarray) -> BoxTable:
        """The boxes at ``index`` (indices or a boolean mask) as a :class:`BoxTable`."""
        return BoxTable(
            frame=self.frame[index],
            xy=np.ascontiguousarray(self.xyz[index, :2]),
            label=self.label[index],
            track=self.track[index],
            score=self.score[index],
        )


@dataclass(frozen=True, eq=False)
class Prepared:
    """Everything the metric computation needs: frames, ground truth and results after filtering,
    mean scores and interpolation; ``meta`` is the submission's ``meta``."""

    frames: Frames
    gt: BoxTable
    pred: BoxTable
    meta: dict


def load_frames(dataroot: str | os.PathLike[str], version: str, split: str) -> Frames:
    """The samples of ``split`` with integer timestamps and ego positions."""
    from easypoly.datasets.nuscenes.tables import load_split, load_table

    info = load_split(dataroot, version, split)
    stamps = {r["token"]: r["timestamp"] for r in load_table(dataroot, version, "sample")}
    tokens = info.sample_tokens
    scene = np.concatenate(
        [np.full(len(s.sample_tokens), i, dtype=np.int64) for i, s in enumerate(info.scenes)]
    )
    ego = np.concatenate([s.ego_translation[:, :2] for s in info.scenes], axis=0)
    return Frames(
        tokens=tokens,
        scene=scene,
        timestamp=np.array([stamps[t] for t in tokens], dtype=np.int64),
        ego_xy=np.ascontiguousarray(ego, dtype=np.float64),
    )


def load_ground_truth(
    dataroot: str | os.PathLike[str], version: str, frames: Frames
) -> tuple[RawBoxes, list[tuple[int, list, list, list]]]:
    """Tracking-class annotations of the split's samples in ``sample_annotation`` order (``track``
    numbers the instances of each scene) and the bike racks ``(frame, translation, size,
    rotation)``."""
    from easypoly.datasets.nuscenes.tables import load_table, table_path

    root = Path(dataroot)
    categories = {r["token"]: r["name"] for r in load_table(root, version, "category")}
    inst_class: dict[str, int] = {}
    racks_instances: set[str] = set()
    instance_table = load_table(root, version, "instance")
    known = {r["token"] for r in instance_table}
    for r in instance_table:
        name = categories.get(r["category_token"])
        if name is None:
            raise InputError(
                f"{table_path(root, version, 'instance')}: instance {r['token']} has unknown "
                f"category {r['category_token']}"
            )
        cls = TRACKING_CATEGORIES.get(name)
        if cls is not None:
            inst_class[r["token"]] = _CLASS_INDEX[cls]
        elif name == BIKE_RACK_CATEGORY:
            racks_instances.add(r["token"])
    frame_of = {t: i for i, t in enumerate(frames.tokens)}
    ann_path = table_path(root, version, "sample_annotation")
    frame, xyz, label, inst, num_pts, racks = [], [], [], [], [], []
    for r in load_table(root, version, "sample_annotation"):
        f = frame_of.get(r["sample_token"])
        if f is None:
            continue
        token = r["instance_token"]
        cls = inst_class.get(token)
        if cls is None:
            if token not in known:
                raise InputError(
                    f"{ann_path}: annotation {r.get('token')} refers to unknown instance {token}"
                )
            if token in racks_instances:
                racks.append((f, r["translation"], r["size"], r["rotation"]))
            continue
        try:
            pts = int(r["num_lidar_pts"]) + int(r["num_radar_pts"])
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"{ann_path}: annotation {r.get('token')} needs integer 'num_lidar_pts' and "
                "'num_radar_pts'"
            ) from None
        frame.append(f)
        xyz.append(r["translation"])
        label.append(cls)
        inst.append(token)
        num_pts.append(pts)
    instances: dict[tuple[int, str], int] = {}  # a track never leaves its scene
    scene = frames.scene
    keys = zip(scene[frame].tolist(), inst, strict=True)
    track = np.array([instances.setdefault(key, len(instances)) for key in keys], dtype=np.int64)
    n = len(frame)
    raw = RawBoxes(
        frame=np.array(frame, dtype=np.int64),
        xyz=np.array(xyz, dtype=np.float64).reshape(n, 3),
        label=np.array(label, dtype=np.int64),
        track=track,
        score=np.full(n, -1.0),
        num_pts=np.array(num_pts, dtype=np.int64),
    )
    order = np.argsort(raw.frame, kind="stable")
    raw = _take_raw(raw, order)
    _check_unique(raw, lambda i: f"{ann_path}: instance {inst[order[i]]}", frames)
    return raw, racks


def _take_raw(raw: RawBoxes, index: np.ndarray) -> RawBoxes:
    return RawBoxes(
        frame=raw.frame[index],
        xyz=raw.xyz[index],
        label=raw.label[index],
        track=raw.track[index],
        score=raw.score[index],
        num_pts=raw.num_pts[index],
    )


def _check_unique(raw: RawBoxes, what, frames: Frames) -> None:
    """InputError when a track has two boxes in one sample (the devkit fails on it)."""
    if len(raw.frame) < 2:
        return
    key = raw.track * len(frames.tokens) + raw.frame
    order = np.argsort(key, kind="stable")
    dup = np.flatnonzero(key[order][1:] == key[order][:-1])
    if len(dup):
        i = int(order[dup[0] + 1])
        raise InputError(
            f"{what(i)} has two boxes in sample {frames.tokens[raw.frame[i]]} "
            "(one box per track and sample)"
        )


_VECTOR_FIELDS = (("translation", 3), ("size", 3), ("rotation", 4), ("velocity", 2))


def _box_error(box: object, where: str) -> str | None:
    """What is wrong with one submission box (None when nothing the evaluation checks is)."""
    if not isinstance(box, dict):
        return f"{where}: expected an object"
    for key, n in _VECTOR_FIELDS:
        value = box.get(key)
        if not isinstance(value, list) or len(value) != n:
            return f"{where}: '{key}' must be a list of {n} numbers, got {value!r}"
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            return f"{where}: '{key}' must be a list of {n} numbers, got {value!r}"
    name = box.get("tracking_name")
    if not isinstance(name, str) or name not in _CLASS_INDEX:
        return (
            f"{where}: tracking_name {name!r} is not one of {', '.join(NUSCENES_TRACKING_CLASSES)}"
        )
    tid = box.get("tracking_id")
    if not isinstance(tid, str | int) or isinstance(tid, bool):
        return f"{where}: bad tracking_id {tid!r}"
    score = box.get("tracking_score", -1.0)
    if not isinstance(score, int | float) or isinstance(score, bool) or score != score:
        return f"{where}: bad tracking_score {score!r}"
    pts = box.get("num_pts", -1)
    if not isinstance(pts, int) or isinstance(pts, bool):
        return f"{where}: bad num_pts {pts!r}"
    return None


def _first_bad_box(path: Path, token: str, boxes: list) -> InputError:
    """The InputError naming the first invalid box of a sample whose fast read failed."""
    seen: set = set()
    for i, box in enumerate(boxes):
        where = f"{path}: sample {token} box {i}"
        message = _box_error(box, where)
        if message is not None:
            return InputError(message)
        if box["tracking_id"] in seen:
            return InputError(f"{where}: tracking_id {box['tracking_id']!r} appears twice")
        seen.add(box["tracking_id"])
    return InputError(f"{path}: sample {token}: invalid boxes")


def load_results(
    results_path: str | os.PathLike[str], frames: Frames, predefined_split: bool
) -> tuple[RawBoxes, dict]:
    """The submission's boxes of the split's samples, in sample and file order, and its ``meta``.

    Every split sample must be present (an empty list when it has no box); samples outside the
    split are errors for the devkit's predefined splits and ignored for custom splits, as the
    devkit does (it asserts on the first and filters the second), with an
    :class:`~easypoly.errors.InputWarning` that counts them. A sample token repeated as a key
    is an error (JSON readers, the devkit's too, would keep its last copy only).
    Each box needs ``translation`` (3), ``size`` (3), ``rotation`` (4), ``velocity`` (2),
    ``tracking_id`` (string or integer, once per sample), ``tracking_name`` (a tracking class);
    ``tracking_score`` (default -1) and ``num_pts`` (default -1: unknown) are optional.
    """
    path = Path(results_path)
    data, key_count = load_json_counting(path, SAMPLE_TOKEN_KEY)
    if not isinstance(data, dict) or not isinstance(data.get("results"), dict):
        raise InputError(f"{path}: expected an object with a 'results' mapping")
    if "meta" not in data:
        raise InputError(f"{path}: no 'meta' field")
    results = data["results"]
    check_no_lost_records(path, results, key_count)
    if len(results) != len(frames.tokens):
        index = set(frames.tokens)
        foreign = [t for t in results if t not in index]
        if foreign and predefined_split:
            raise InputError(f"{path}: sample {foreign[0]} is not in the evaluated split")
        if foreign:
            warnings.warn(
                f"{path}: {len(foreign)} result samples are not in the evaluated (custom) split "
                f"and are ignored, as the devkit ignores them (first: {foreign[0]})",
                InputWarning,
                stacklevel=2,
            )
    frame: list[int] = []
    xyz: list = []
    vectors: list = []
    label: list[int] = []
    track: list[int] = []
    score: list = []
    num_pts: list = []
    tracks: dict[tuple[int, object], int] = {}
    classes = _CLASS_INDEX
    for f, token in enumerate(frames.tokens):
        boxes = results.get(token)
        if boxes is None:
            raise InputError(
                f"{path}: sample {token} of the split is missing (every sample needs an entry, "
                "an empty list when it has no box)"
            )
        if not isinstance(boxes, list):
            raise InputError(f"{path}: sample {token}: expected a list of boxes")
        if not boxes:
            continue
        if len(boxes) > MAX_BOXES_PER_SAMPLE:
            raise InputError(
                f"{path}: sample {token} has {len(boxes)} boxes (at most {MAX_BOXES_PER_SAMPLE})"
            )
        scene = int(frames.scene[f])
        try:
            ids = [b["tracking_id"] for b in boxes]
            labels = [classes[b["tracking_name"]] for b in boxes]
            keys = [tracks.setdefault((scene, i), len(tracks)) for i in ids]
            vectors.extend((b["size"], b["rotation"], b["velocity"]) for b in boxes)
            xyz.extend(b["translation"] for b in boxes)
            score.extend(b.get("tracking_score", -1.0) for b in boxes)
            num_pts.extend(b.get("num_pts", -1) for b in boxes)
        except (KeyError, TypeError):
            raise _first_bad_box(path, token, boxes) from None
        if len(set(keys)) != len(keys) or not all(type(i) is str or type(i) is int for i in ids):
            raise _first_bad_box(path, token, boxes)
        frame.extend([f] * len(boxes))
        label.extend(labels)
        track.extend(keys)
    n = len(frame)
    try:
        xyz_arr = np.array(xyz, dtype=np.float64).reshape(n, 3)
        np.array([v[0] for v in vectors], dtype=np.float64).reshape(n, 3)
        np.array([v[1] for v in vectors], dtype=np.float64).reshape(n, 4)
        np.array([v[2] for v in vectors], dtype=np.float64).reshape(n, 2)
        score_arr = np.array(score, dtype=np.float64)
        pts_arr = np.array(num_pts, dtype=np.int64)
        ok = not np.isnan(score_arr).any() and np.isfinite(xyz_arr).all()
    except (TypeError, ValueError):
        ok = False
    if not ok:
        for token in frames.tokens:
            for i, box in enumerate(results[token]):
                message = _box_error(box, f"{path}: sample {token} box {i}")
                if message is None and not np.isfinite(np.array(box["translation"], float)).all():
                    message = f"{path}: sample {token} box {i}: translation is not finite"
                if message is not None:
                    raise InputError(message)
        raise InputError(f"{path}: invalid box fields")
    raw = RawBoxes(
        frame=np.array(frame, dtype=np.int64),
        xyz=xyz_arr,
        label=np.array(label, dtype=np.int64),
        track=np.array(track, dtype=np.int64),
        score=score_arr,
        num_pts=pts_arr,
    )
    return raw, data["meta"]


def _rotation_matrices(q: np.ndarray) -> np.ndarray:
    """(K, 4) quaternions ``w, x, y, z`` (normalised here) -> (K, 3, 3) rotation matrices."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def in_bike_racks(points: np.ndarray, frame: np.ndarray, racks: list) -> np.ndarray:
    """(N,) bool: whether each (N, 3) point lies in a bike rack of its frame (closed box test:
    projections on the box edges from one corner within the edge lengths, as the devkit tests)."""
    inside = np.zeros(len(points), dtype=bool)
    if not racks or not len(points):
        return inside
    rack_frame = np.array([r[0] for r in racks], dtype=np.int64)
    centre = np.array([r[1] for r in racks], dtype=np.float64).reshape(-1, 3)
    wlh = np.array([r[2] for r in racks], dtype=np.float64).reshape(-1, 3)
    rot = _rotation_matrices(np.array([r[3] for r in racks], dtype=np.float64).reshape(-1, 4))
    half = np.stack([wlh[:, 1], wlh[:, 0], wlh[:, 2]], axis=1) / 2  # along the box x, y, z axes
    corner = centre + np.einsum("kij,kj->ki", rot, half)
    edges = -2 * half[:, :, None] * np.transpose(rot, (0, 2, 1))  # (K, 3 axes, 3 coords)
    for k in range(len(racks)):
        sel = np.flatnonzero(frame == rack_frame[k])
        if not len(sel):
            continue
        v = points[sel] - corner[k]
        proj = v @ edges[k].T
        lim = np.einsum("ij,ij->i", edges[k], edges[k])
        inside[sel] |= ((proj >= 0) & (proj <= lim)).all(axis=1)
    return inside


def filter_boxes(raw: RawBoxes, frames: Frames, racks: list) -> np.ndarray:
    """Boolean mask of the boxes the devkit keeps: within the class range of the ego position,
    not known to hold zero points, and (bicycles, motorcycles) not inside a bike rack."""
    d = raw.xyz[:, :2] - frames.ego_xy[raw.frame]
    dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    limit = np.array([CLASS_RANGE[c] for c in NUSCENES_TRACKING_CLASSES], dtype=np.float64)
    keep = (dist < limit[raw.label]) & (raw.num_pts != 0)
    bikes = np.isin(raw.label, [_CLASS_INDEX[c] for c in RACK_FILTERED_CLASSES]) & keep
    if racks and bikes.any():
        idx = np.flatnonzero(bikes)
        keep[idx[in_bike_racks(raw.xyz[idx], raw.frame[idx], racks)]] = False
    return keep


def track_mean_scores(track: np.ndarray, score: np.ndarray) -> np.ndarray:
    """(N,) the mean score of each box's track, bit for bit ``np.mean`` over the track's scores in
    box order (rows of equal length are summed together; numpy sums each row pairwise)."""
    if not len(track):
        return score.copy()
    order = np.argsort(track, kind="stable")
    t = track[order]
    starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
    lengths = np.diff(np.r_[starts, len(t)])
    means = np.empty(len(starts))
    s_sorted = score[order]
    for length in np.unique(lengths):
        groups = np.flatnonzero(lengths == length)
        rows = starts[groups][:, None] + np.arange(length)[None, :]
        means[groups] = s_sorted[rows].sum(axis=1) / length
    out = np.empty_like(score)
    out[order] = np.repeat(means, lengths)
    return out


def interpolate(boxes: BoxTable, frames: Frames) -> BoxTable:
    """Fill the frames missing inside each track, as the devkit does, and order every frame as
    the devkit does: the original boxes, then the interpolated ones in order of their track's
    first appearance.

    A box interpolated at time ``t`` between the track's boxes at ``t_l < t < t_r`` gets
    ``(1 - r) * left + r * right`` with ``r = (t_r - t) / (t_r - t_l)`` (sic), the class and id of
    the right box.
    """
    n = len(boxes)
    if n < 2:
        return boxes
    order = np.lexsort((boxes.frame, boxes.track))
    tr, fr = boxes.track[order], boxes.frame[order]
    gap = np.flatnonzero((tr[1:] == tr[:-1]) & (fr[1:] - fr[:-1] > 1))
    if not len(gap):
        return boxes
    left, right = order[gap], order[gap + 1]
    missing = boxes.frame[right] - boxes.frame[left] - 1
    left_r = np.repeat(left, missing)
    right_r = np.repeat(right, missing)
    step = np.arange(len(left_r)) - np.repeat(np.cumsum(missing) - missing, missing) + 1
    new_frame = boxes.frame[left_r] + step
    ts = frames.timestamp
    t_right = ts[boxes.frame[right_r]]
    r = (t_right - ts[new_frame]).astype(np.float64) / (t_right - ts[boxes.frame[left_r]]).astype(
        np.float64
    )
    keep = 1.0 - r
    new_xy = keep[:, None] * boxes.xy[left_r] + r[:, None] * boxes.xy[right_r]
    new_score = keep * boxes.score[left_r] + r * boxes.score[right_r]
    # First appearance of each track = its first box in (frame, file) order.
    first = np.full(int(boxes.track.max()) + 1, n, dtype=np.int64)
    np.minimum.at(first, boxes.track, np.arange(n))
    rank = np.r_[np.arange(n), first[boxes.track[right_r]]]
    frame_all = np.r_[boxes.frame, new_frame]
    is_new = np.r_[np.zeros(n, dtype=np.int8), np.ones(len(new_frame), dtype=np.int8)]
    final = np.lexsort((rank, is_new, frame_all))
    return BoxTable(
        frame=frame_all[final],
        xy=np.ascontiguousarray(np.concatenate([boxes.xy, new_xy])[final]),
        label=np.r_[boxes.label, boxes.label[right_r]][final],
        track=np.r_[boxes.track, boxes.track[right_r]][final],
        score=np.r_[boxes.score, new_score][final],
    )


def prepare(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    results_path: str | os.PathLike[str],
) -> Prepared:
    """Read, filter, score-average and interpolate ground truth and results of ``split``."""
    from easypoly.datasets.nuscenes.tables import PREDEFINED_SPLITS

    frames = load_frames(dataroot, version, split)
    gt_raw, racks = load_ground_truth(dataroot, version, frames)
    pred_raw, meta = load_results(results_path, frames, split in PREDEFINED_SPLITS)
    gt_keep = filter_boxes(gt_raw, frames, racks)
    pred_keep = filter_boxes(pred_raw, frames, racks)
    gt = gt_raw.table(gt_keep)
    pred = pred_raw.table(pred_keep)
    pred = replace(pred, score=track_mean_scores(pred.track, pred.score))
    return Prepared(
        frames=frames,
        gt=interpolate(gt, frames),
        pred=interpolate(pred, frames),
        meta=meta,
    )
