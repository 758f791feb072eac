"""Ground-truth annotations of a split, read from ``sample_annotation`` without the devkit."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID
from easypoly.datasets.nuscenes.tables import Split, load_table, table_path
from easypoly.errors import InputError

#: nuScenes category -> tracking class, the mapping of the devkit's ``category_to_tracking_name``.
TRACKING_CATEGORIES: dict[str, str] = {
    "vehicle.bicycle": "bicycle",
    "vehicle.bus.bendy": "bus",
    "vehicle.bus.rigid": "bus",
    "vehicle.car": "car",
    "vehicle.motorcycle": "motorcycle",
    "human.pedestrian.adult": "pedestrian",
    "human.pedestrian.child": "pedestrian",
    "human.pedestrian.construction_worker": "pedestrian",
    "human.pedestrian.police_officer": "pedestrian",
    "vehicle.trailer": "trailer",
    "vehicle.truck": "truck",
}

#: Category of the bike racks inside which the devkit ignores bicycles and motorcycles.
BIKE_RACK_CATEGORY = "static_object.bicycle_rack"


def category_to_tracking_name(category: str) -> str | None:
    """Tracking class of a nuScenes category, or None when it is not tracked."""
    return TRACKING_CATEGORIES.get(category)


@dataclass(frozen=True, eq=False)
class GroundTruthFrame:
    """Annotations of one sample.

    ``boxes``: the N tracking-class annotations (score 1, velocity as the devkit's
    ``box_velocity``, NaN where it gives none); ``instance_tokens``: N instance tokens (the
    ground-truth track ids); ``num_pts`` (N,) lidar + radar points; ``bike_racks`` (K, 7) box7 of
    the sample's bike racks.
    """

    boxes: Boxes
    instance_tokens: list[str]
    num_pts: np.ndarray
    bike_racks: np.ndarray


def _box_velocity(ann: dict, anns: dict[str, dict], stamp: dict[str, float]) -> list[float]:
    """Velocity (vx, vy) m/s by centred differences over prev/next, as the devkit computes it."""
    has_prev, has_next = ann["prev"] != "", ann["next"] != ""
    if not (has_prev or has_next):
        return [np.nan, np.nan]
    first = anns[ann["prev"]] if has_prev else ann
    last = anns[ann["next"]] if has_next else ann
    dt = stamp[last["sample_token"]] - stamp[first["sample_token"]]
    if dt > (3.0 if has_prev and has_next else 1.5):
        return [np.nan, np.nan]
    return [
        (last["translation"][0] - first["translation"][0]) / dt,
        (last["translation"][1] - first["translation"][1]) / dt,
    ]


def load_ground_truth(split: Split) -> dict[str, GroundTruthFrame]:
    """Ground truth of every sample of ``split`` (tracking classes, ids = instance tokens)."""
    root, version = split.dataroot, split.version
    categories = {r["token"]: r["name"] for r in load_table(root, version, "category")}
    instance_category = {
        r["token"]: categories.get(r["category_token"], "")
        for r in load_table(root, version, "instance")
    }
    stamp = {r["token"]: r["timestamp"] * 1e-6 for r in load_table(root, version, "sample")}
    ann_path = table_path(root, version, "sample_annotation")
    anns = {r["token"]: r for r in load_table(root, version, "sample_annotation")}
    by_sample: dict[str, list[dict]] = {token: [] for token in split.sample_tokens}
    for ann in anns.values():
        if ann["sample_token"] in by_sample:
            by_sample[ann["sample_token"]].append(ann)

    out: dict[str, GroundTruthFrame] = {}
    for token, records in by_sample.items():
        tracked, racks, names = [], [], []
        for ann in records:
            if ann["instance_token"] not in instance_category:
                raise InputError(
                    f"{ann_path}: annotation {ann['token']} refers to unknown instance "
                    f"{ann['instance_token']}"
                )
            category = instance_category[ann["instance_token"]]
            name = category_to_tracking_name(category)
            if name is not None:
                tracked.append(ann)
                names.append(name)
            elif category == BIKE_RACK_CATEGORY:
                racks.append(ann)
        try:  # the velocity is set after validation: NaN where the devkit gives none
            boxes = (
                Boxes.from_nuscenes(
                    translation=[a["translation"] for a in tracked],
                    size=[a["size"] for a in tracked],
                    rotation=[a["rotation"] for a in tracked],
                    label=np.array([CLASS_ID[n] for n in names], dtype=np.int64),
                ).replace(
                    velocity=np.array(
                        [_box_velocity(a, anns, stamp) for a in tracked], dtype=np.float64
                    ).reshape(-1, 2)
                )
                if tracked
                else Boxes.empty()
            )
            rack_boxes = (
                Boxes.from_nuscenes(
                    translation=[a["translation"] for a in racks],
                    size=[a["size"] for a in racks],
                    rotation=[a["rotation"] for a in racks],
                ).box7()
                if racks
                else np.zeros((0, 7))
            )
        except InputError as error:
            raise InputError(f"{ann_path}: sample {token}: {error}") from None
        out[token] = GroundTruthFrame(
            boxes=boxes,
            instance_tokens=[a["instance_token"] for a in tracked],
            num_pts=np.array(
                [a.get("num_lidar_pts", 0) + a.get("num_radar_pts", 0) for a in tracked],
                dtype=np.int64,
            ),
            bike_racks=rack_boxes,
        )
    return out
