"""Write a simulated world as a nuScenes-format dataroot and a detection-submission JSON.

The dataroot holds the 13 tables the nuScenes devkit loads (``<dataroot>/<version>/*.json``),
``<dataroot>/<version>/splits.json`` with the custom split, and a small map PNG (never read by
the tracking evaluation, but the devkit requires the file). Only LIDAR_TOP key-frame
``sample_data`` records exist (no sweeps, images or point clouds). Worlds not drawn by the
simulator (converted real data) may name their scenes, give scenes fewer key frames than the
world's T, another key-frame interval and per-frame box heights (:func:`write_dataroot`).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from easypoly.boxes import quaternion_from_yaw
from easypoly.io_utils import atomic_write_bytes, atomic_write_json
from easypoly.sim.detector import DETECTION_NAMES, SimDetections
from easypoly.sim.truth import ATTRIBUTES, CATEGORIES, KEY_DT, WorldTruth

MAP_FILE = "maps/synth_semantic_prior.png"
_VISIBILITY = (("1", "v0-40"), ("2", "v40-60"), ("3", "v60-80"), ("4", "v80-100"))
_START_US = 1_533_000_000_000_000
_SCENE_STRIDE_US = 100_000_000  # scene start timestamps are a multiple of this apart
DECIMALS = 4  # metres and m/s are written to 0.1 mm (mm/s)
ROT_DECIMALS = 8


def _tokens(rng: np.random.Generator, n: int) -> list[str]:
    """``n`` random 32-hex-digit tokens."""
    raw = rng.bytes(16 * n).hex()
    return [raw[32 * i : 32 * i + 32] for i in range(n)]


def _png(width: int, height: int) -> bytes:
    """A valid 8-bit greyscale PNG of zeros."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return (
            struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)
        )

    raw = b"".join(b"\x00" + bytes(width) for _ in range(height))
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )


def write_dataroot(
    world: WorldTruth,
    dataroot: Path,
    version: str,
    split: str,
    seed: int,
    *,
    scene_names: Sequence[str] | None = None,
    scene_samples: np.ndarray | None = None,
    key_dt: float = KEY_DT,
    z: np.ndarray | None = None,
    source: str = "synthetic",
) -> tuple[list[str], list[str]]:
    """Write the tables; return (scene names, sample tokens indexed ``scene * T + key frame``).

    Optional: ``scene_names`` (S,) (default ``scene-synth-0000``, ...); ``scene_samples`` (S,)
    key frames of each scene, at most T (default T; the frames beyond are not written and their
    tokens are ``""``); ``key_dt`` s between key frames; ``z`` (N, T) box-centre heights per
    frame (m) instead of ``world.z`` (N,); ``source`` names the data in the descriptions.
    """
    rng = np.random.default_rng([seed, 3])
    S, T = world.n_scenes, world.n_samples
    n_samples = [T] * S if scene_samples is None else [int(n) for n in scene_samples]
    if len(n_samples) != S or not all(1 <= n <= T for n in n_samples):
        raise ValueError(f"scene_samples must be {S} counts in [1, {T}], got {n_samples}")
    table_dir = dataroot / version
    (dataroot / "maps").mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(dataroot / MAP_FILE, _png(16, 16))

    category_tokens = _tokens(rng, len(CATEGORIES))
    attribute_tokens = _tokens(rng, len(ATTRIBUTES))
    category = [
        {"token": tok, "name": c[0], "description": f"{source} {c[0]}", "index": i}
        for i, (tok, c) in enumerate(zip(category_tokens, CATEGORIES, strict=True))
    ]
    attribute = [
        {"token": tok, "name": name, "description": f"{source} {name}"}
        for tok, name in zip(attribute_tokens, ATTRIBUTES, strict=True)
    ]
    visibility = [
        {"token": tok, "level": level, "description": f"visibility {level}"}
        for tok, level in _VISIBILITY
    ]
    sensor_token = _tokens(rng, 1)[0]
    sensor = [{"token": sensor_token, "channel": "LIDAR_TOP", "modality": "lidar"}]

    log_tokens = _tokens(rng, S)
    cs_tokens = _tokens(rng, S)
    scene_tokens = _tokens(rng, S)
    sample_tokens = _tokens(rng, S * T)
    sd_tokens = _tokens(rng, S * T)
    pose_tokens = _tokens(rng, S * T)
    names = [f"scene-synth-{i:04d}" for i in range(S)] if scene_names is None else list(scene_names)
    if len(names) != S:
        raise ValueError(f"scene_names must hold {S} names, got {len(names)}")
    log = [
        {
            "token": log_tokens[i],
            "logfile": f"synth-log-{i:04d}",
            "vehicle": "synth-ego",
            "date_captured": "2026-01-01",
            "location": "synth-city",
        }
        for i in range(S)
    ]
    calibrated_sensor = [
        {
            "token": cs_tokens[i],
            "sensor_token": sensor_token,
            "translation": [0.94, 0.0, 1.84],
            "rotation": [0.7071067811865476, 0.0, 0.0, 0.7071067811865476],
            "camera_intrinsic": [],
        }
        for i in range(S)
    ]
    map_table = [
        {
            "token": _tokens(rng, 1)[0],
            "log_tokens": log_tokens,
            "category": "semantic_prior",
            "filename": MAP_FILE,
        }
    ]

    key_us = round(key_dt * 1e6)
    stride = _SCENE_STRIDE_US * -(-(T * key_us) // _SCENE_STRIDE_US)
    timestamps = (
        (_START_US + np.arange(S)[:, None] * stride + np.arange(T)[None, :] * key_us)
        .reshape(-1)
        .tolist()
    )
    ego_q = quaternion_from_yaw(world.ego_yaw.reshape(-1)).round(ROT_DECIMALS).tolist()
    ego_t = np.concatenate([world.ego_xy.reshape(-1, 2), np.zeros((S * T, 1))], axis=1)
    ego_t = ego_t.round(DECIMALS).tolist()
    scene, sample, sample_data, ego_pose = [], [], [], []
    for i in range(S):
        base, n = i * T, n_samples[i]
        sample_tokens[base + n : base + T] = [""] * (T - n)
        scene.append(
            {
                "token": scene_tokens[i],
                "log_token": log_tokens[i],
                "nbr_samples": n,
                "first_sample_token": sample_tokens[base],
                "last_sample_token": sample_tokens[base + n - 1],
                "name": names[i],
                "description": f"{source} scene",
            }
        )
        for j in range(n):
            k = base + j
            prev = sample_tokens[k - 1] if j > 0 else ""
            nxt = sample_tokens[k + 1] if j < n - 1 else ""
            sample.append(
                {
                    "token": sample_tokens[k],
                    "timestamp": timestamps[k],
                    "prev": prev,
                    "next": nxt,
                    "scene_token": scene_tokens[i],
                }
            )
            sample_data.append(
                {
                    "token": sd_tokens[k],
                    "sample_token": sample_tokens[k],
                    "ego_pose_token": pose_tokens[k],
                    "calibrated_sensor_token": cs_tokens[i],
                    "timestamp": timestamps[k],
                    "fileformat": "pcd",
                    "is_key_frame": True,
                    "height": 0,
                    "width": 0,
                    "filename": f"samples/LIDAR_TOP/{names[i]}__LIDAR_TOP__{timestamps[k]}.pcd.bin",
                    "prev": sd_tokens[k - 1] if j > 0 else "",
                    "next": sd_tokens[k + 1] if j < n - 1 else "",
                }
            )
            ego_pose.append(
                {
                    "token": pose_tokens[k],
                    "timestamp": timestamps[k],
                    "rotation": ego_q[k],
                    "translation": ego_t[k],
                }
            )

    # Instances and annotations (object-major, time-ordered within an object).
    obj, frame = np.nonzero(world.present)
    if np.any(frame >= np.array(n_samples)[world.scene[obj]]):
        raise ValueError("objects present at key frames beyond the end of their scene")
    n_ann = len(obj)
    ann_tokens = _tokens(rng, n_ann)
    objects = np.unique(obj)
    inst_token_of = dict(zip(objects.tolist(), _tokens(rng, len(objects)), strict=True))
    same_prev = np.zeros(n_ann, bool)
    same_prev[1:] = obj[1:] == obj[:-1]
    same_next = np.zeros(n_ann, bool)
    same_next[:-1] = obj[:-1] == obj[1:]
    sample_idx = (world.scene[obj] * T + frame).tolist()
    height = world.z[obj] if z is None else z[obj, frame]
    xyz = np.concatenate([world.xy[obj, frame], height[:, None]], axis=1)
    xyz = xyz.round(DECIMALS).tolist()
    size = world.size[obj].round(DECIMALS).tolist()
    rot = quaternion_from_yaw(world.yaw[obj, frame]).round(ROT_DECIMALS).tolist()
    vis = (4 - world.occlusion[obj, frame].astype(np.int64)).astype(str).tolist()
    attr = world.attribute[obj, frame].tolist()
    lidar = world.lidar_pts[obj, frame].tolist()
    radar = world.radar_pts[obj, frame].tolist()
    obj_l = obj.tolist()
    sample_annotation = []
    for a in range(n_ann):
        sample_annotation.append(
            {
                "token": ann_tokens[a],
                "sample_token": sample_tokens[sample_idx[a]],
                "instance_token": inst_token_of[obj_l[a]],
                "visibility_token": vis[a],
                "attribute_tokens": [attribute_tokens[attr[a]]] if attr[a] >= 0 else [],
                "translation": xyz[a],
                "size": size[a],
                "rotation": rot[a],
                "prev": ann_tokens[a - 1] if same_prev[a] else "",
                "next": ann_tokens[a + 1] if same_next[a] else "",
                "num_lidar_pts": lidar[a],
                "num_radar_pts": radar[a],
            }
        )
    first = np.flatnonzero(~same_prev)
    last = np.flatnonzero(~same_next)
    instance = [
        {
            "token": inst_token_of[obj_l[f]],
            "category_token": category_tokens[int(world.category[obj_l[f]])],
            "nbr_annotations": int(lst - f + 1),
            "first_annotation_token": ann_tokens[f],
            "last_annotation_token": ann_tokens[lst],
        }
        for f, lst in zip(first.tolist(), last.tolist(), strict=True)
    ]

    tables = {
        "category": category,
        "attribute": attribute,
        "visibility": visibility,
        "instance": instance,
        "sensor": sensor,
        "calibrated_sensor": calibrated_sensor,
        "ego_pose": ego_pose,
        "log": log,
        "scene": scene,
        "sample": sample,
        "sample_data": sample_data,
        "sample_annotation": sample_annotation,
        "map": map_table,
    }
    for name, records in tables.items():
        atomic_write_json(table_dir / f"{name}.json", records)
    atomic_write_json(table_dir / "splits.json", {split: names})
    return names, sample_tokens


def write_detections(dets: SimDetections, sample_tokens: list[str], path: Path, meta: dict) -> None:
    """Write ``dets`` as a nuScenes detection submission covering every sample.

    ``sample_tokens`` as :func:`write_dataroot` returns them (``""`` for unwritten samples).
    """
    rot = quaternion_from_yaw(dets.yaw).round(ROT_DECIMALS).tolist()
    center = dets.center.round(DECIMALS).tolist()
    size = dets.size.round(DECIMALS).tolist()
    vel = dets.velocity.round(DECIMALS).tolist()
    score = dets.score.tolist()
    names = [DETECTION_NAMES[i] for i in dets.label.tolist()]
    attrs = [ATTRIBUTES[i] if i >= 0 else "" for i in dets.attribute.tolist()]
    results: dict[str, list[dict]] = {tok: [] for tok in sample_tokens if tok}
    if not all(sample_tokens[s] for s in np.unique(dets.sample).tolist()):
        raise ValueError("detections on key frames beyond the end of their scene")
    for i, s in enumerate(dets.sample.tolist()):
        results[sample_tokens[s]].append(
            {
                "sample_token": sample_tokens[s],
                "translation": center[i],
                "size": size[i],
                "rotation": rot[i],
                "velocity": vel[i],
                "detection_name": names[i],
                "detection_score": score[i],
                "attribute_name": attrs[i],
            }
        )
    atomic_write_json(path, {"meta": meta, "results": results})
