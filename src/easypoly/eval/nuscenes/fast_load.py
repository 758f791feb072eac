"""Readers of the split's samples, its ground truth and a submission, with the devkit's checks."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.datasets.nuscenes._json import (
    SAMPLE_TOKEN_KEY,
    check_no_lost_records,
    load_json_counting,
)
from easypoly.datasets.nuscenes.annotations import BIKE_RACK_CATEGORY, TRACKING_CATEGORIES
from easypoly.datasets.nuscenes.submission import MAX_BOXES_PER_SAMPLE
from easypoly.errors import InputError, InputWarning
from easypoly.eval.nuscenes.fast_boxes import CLASS_INDEX, Frames, RawBoxes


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
            inst_class[r["token"]] = CLASS_INDEX[cls]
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
    if not isinstance(name, str) or name not in CLASS_INDEX:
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
    classes = CLASS_INDEX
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
