"""nuScenes-format readers and writer: tables, detections, submissions, ground truth.

Most tests use a tiny hand-built dataroot (13 tables, splits.json, map PNG) with known values;
one reads a simulated world."""

from __future__ import annotations

import json
import math
import struct
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import orjson
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID, NUSCENES_TRACKING_CLASSES
from easypoly.datasets.nuscenes import (
    TRACKING_CATEGORIES,
    config_path_for,
    load_ground_truth,
    load_split,
    read_detections,
    read_submission,
    submission_from_ground_truth,
    write_submission,
)
from easypoly.datasets.nuscenes.tables import TABLE_NAMES
from easypoly.errors import InputError, InputWarning
from easypoly.tracks import TrackBoxes

# --------------------------------------------------------------------------- tiny world


@dataclass(frozen=True)
class TinyWorld:
    dataroot: Path
    version: str
    split: str


def _png(path: Path) -> None:
    """A valid 1x1 grey PNG."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    ihdr = struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00\x80"))
    path.write_bytes(data + chunk(b"IEND", b""))


#: (category, start xy, velocity xy, size wlh, frames with zero points)
_OBJECTS = [
    ("vehicle.car", (10.0, 2.0), (3.0, 0.0), (1.9, 4.5, 1.6), ()),
    ("vehicle.car", (-8.0, -4.0), (0.0, 1.0), (1.8, 4.2, 1.5), (2,)),
    ("human.pedestrian.adult", (5.0, 6.0), (0.0, -1.2), (0.6, 0.7, 1.7), ()),
    ("vehicle.truck", (20.0, -10.0), (-2.0, 0.5), (2.5, 8.0, 3.0), ()),
    ("vehicle.bicycle", (-3.0, 8.0), (1.5, 0.5), (0.6, 1.8, 1.2), ()),
    ("movable_object.barrier", (4.0, -3.0), (0.0, 0.0), (0.5, 2.0, 1.0), ()),
]

_CATEGORIES = [
    "vehicle.car",
    "vehicle.truck",
    "vehicle.bicycle",
    "human.pedestrian.adult",
    "movable_object.barrier",
    "static_object.bicycle_rack",
]


def write_tiny_dataroot(
    root: Path,
    scenes: int = 2,
    samples: int = 6,
    version: str = "v1.0-tiny",
    split: str = "tiny_val",
) -> TinyWorld:
    """Write ``scenes`` scenes of ``samples`` key frames (2 Hz) with the objects above."""
    tables: dict[str, list[dict]] = {name: [] for name in TABLE_NAMES}
    tables["category"] = [{"token": f"cat-{c}", "name": c, "description": ""} for c in _CATEGORIES]
    tables["visibility"] = [{"token": "4", "level": "v80-100", "description": ""}]
    tables["sensor"] = [
        {"token": "sensor-lidar", "channel": "LIDAR_TOP", "modality": "lidar"},
        {"token": "sensor-cam", "channel": "CAM_FRONT", "modality": "camera"},
    ]
    tables["calibrated_sensor"] = [
        {
            "token": f"calib-{s}",
            "sensor_token": f"sensor-{s}",
            "translation": [0, 0, 1.8],
            "rotation": [1, 0, 0, 0],
            "camera_intrinsic": [],
        }
        for s in ("lidar", "cam")
    ]
    tables["log"] = [
        {
            "token": "log-0",
            "logfile": "tiny",
            "vehicle": "ego",
            "date_captured": "2026-01-01",
            "location": "tiny-town",
        }
    ]
    (root / "maps").mkdir(parents=True, exist_ok=True)
    _png(root / "maps" / "tiny.png")
    tables["map"] = [
        {
            "token": "map-0",
            "log_tokens": ["log-0"],
            "category": "semantic_prior",
            "filename": "maps/tiny.png",
        }
    ]
    names = []
    for s in range(scenes):
        scene_token = f"scene-tok-{s}"
        names.append(f"tiny-{s:04d}")
        sample_tokens = [f"s{s}-f{f}" for f in range(samples)]
        # The camera sample_data is listed first: readers must pick the LIDAR_TOP one.
        for f, token in enumerate(sample_tokens):
            stamp = 1_000_000_000 + s * 100_000_000 + f * 500_000
            ego = [2.0 * f + 100.0 * s, 0.5 * f, 0.0]
            tables["sample"].append(
                {
                    "token": token,
                    "timestamp": stamp,
                    "scene_token": scene_token,
                    "prev": sample_tokens[f - 1] if f else "",
                    "next": sample_tokens[f + 1] if f + 1 < samples else "",
                }
            )
            for sensor in ("cam", "lidar"):
                pose = f"pose-{sensor}-{token}"
                offset = 0.0 if sensor == "lidar" else 0.3
                tables["ego_pose"].append(
                    {
                        "token": pose,
                        "timestamp": stamp + (sensor == "cam"),
                        "translation": [ego[0] + offset, ego[1], 0.0],
                        "rotation": [1.0, 0.0, 0.0, 0.0],
                    }
                )
                tables["sample_data"].append(
                    {
                        "token": f"sd-{sensor}-{token}",
                        "sample_token": token,
                        "ego_pose_token": pose,
                        "calibrated_sensor_token": f"calib-{sensor}",
                        "timestamp": stamp,
                        "fileformat": "pcd" if sensor == "lidar" else "jpg",
                        "is_key_frame": True,
                        "height": 0,
                        "width": 0,
                        "filename": f"samples/{sensor}/{token}",
                        "prev": "",
                        "next": "",
                    }
                )
        objects = list(_OBJECTS) + [
            ("static_object.bicycle_rack", (-3.0, 8.0), (0, 0), (1.5, 3.0, 1.0), ())
        ] * (s == 1)
        for o, (category, start, vel, size, hidden) in enumerate(objects):
            instance = f"inst-{s}-{o}"
            ann_tokens = [f"ann-{s}-{o}-{f}" for f in range(samples)]
            tables["instance"].append(
                {
                    "token": instance,
                    "category_token": f"cat-{category}",
                    "nbr_annotations": samples,
                    "first_annotation_token": ann_tokens[0],
                    "last_annotation_token": ann_tokens[-1],
                }
            )
            yaw = math.atan2(vel[1], vel[0]) if any(vel) else 0.3
            for f, token in enumerate(ann_tokens):
                x = start[0] + 100.0 * s + vel[0] * 0.5 * f
                y = start[1] + vel[1] * 0.5 * f
                tables["sample_annotation"].append(
                    {
                        "token": token,
                        "sample_token": sample_tokens[f],
                        "instance_token": instance,
                        "visibility_token": "4",
                        "attribute_tokens": [],
                        "translation": [x, y, size[2] / 2],
                        "size": list(size),
                        "rotation": [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)],
                        "prev": ann_tokens[f - 1] if f else "",
                        "next": ann_tokens[f + 1] if f + 1 < samples else "",
                        "num_lidar_pts": 0 if f in hidden else 20,
                        "num_radar_pts": 0,
                    }
                )
        tables["scene"].append(
            {
                "token": scene_token,
                "name": names[-1],
                "description": "",
                "log_token": "log-0",
                "nbr_samples": samples,
                "first_sample_token": sample_tokens[0],
                "last_sample_token": sample_tokens[-1],
            }
        )
    table_root = root / version
    table_root.mkdir(parents=True, exist_ok=True)
    for name, records in tables.items():
        (table_root / f"{name}.json").write_bytes(orjson.dumps(records))
    (table_root / "splits.json").write_bytes(orjson.dumps({split: names, "first": names[:1]}))
    return TinyWorld(root, version, split)


@pytest.fixture
def tiny_world(tmp_path: Path) -> TinyWorld:
    return write_tiny_dataroot(tmp_path / "tiny")


@pytest.fixture(scope="session")
def shared_tiny_world(tmp_path_factory: pytest.TempPathFactory) -> TinyWorld:
    """One tiny world for the whole session (tests must not modify it)."""
    return write_tiny_dataroot(tmp_path_factory.mktemp("shared") / "tiny")


# --------------------------------------------------------------------------- TrackBoxes


def test_track_boxes_basics():
    boxes = Boxes.from_arrays(np.zeros((3, 3)), np.ones((3, 3)), np.zeros(3))
    tracks = TrackBoxes(boxes, np.array([4, 5, 6], dtype=np.int32))
    assert len(tracks) == 3 and tracks.ids.dtype == np.int64
    sub = tracks.take(np.array([True, False, True]))
    assert sub.ids.tolist() == [4, 6] and len(sub.boxes) == 2
    assert len(TrackBoxes.empty()) == 0 and TrackBoxes.empty().ids.dtype == np.int64
    with pytest.raises(ValueError, match="shape"):
        TrackBoxes(boxes, np.array([1, 2]))
    with pytest.raises(ValueError, match="integers"):
        TrackBoxes(boxes, np.array([1.0, 2.0, 3.0]))


# --------------------------------------------------------------------------- tables


def test_load_split_orders_samples_and_reads_lidar_pose(tiny_world):
    root = tiny_world.dataroot / tiny_world.version
    # Shuffle the sample table: the order must come from first_sample_token / next.
    samples = orjson.loads((root / "sample.json").read_bytes())
    (root / "sample.json").write_bytes(orjson.dumps(samples[::-1]))
    split = load_split(tiny_world.dataroot, tiny_world.version, tiny_world.split)
    assert [s.name for s in split.scenes] == ["tiny-0000", "tiny-0001"]
    scene = split.scenes[0]
    assert scene.sample_tokens == [f"s0-f{f}" for f in range(6)]
    np.testing.assert_allclose(scene.timestamps, 1000.0 + 0.5 * np.arange(6))
    # LIDAR_TOP pose (the camera pose is offset by 0.3 m in x).
    np.testing.assert_allclose(scene.ego_translation[:, 0], 2.0 * np.arange(6))
    np.testing.assert_allclose(scene.ego_rotation, np.tile([1.0, 0, 0, 0], (6, 1)))
    assert split.sample_tokens[6] == "s1-f0" and split.sample_index["s1-f2"] == (1, 2)
    assert load_split(tiny_world.dataroot, tiny_world.version, "first").sample_tokens == [
        f"s0-f{f}" for f in range(6)
    ]


def _edit_table(world, table, edit):
    path = world.dataroot / world.version / f"{table}.json"
    records = orjson.loads(path.read_bytes())
    edit(records)
    path.write_bytes(orjson.dumps(records))


def _set(records, token, **fields):
    next(r for r in records if r["token"] == token).update(fields)


@pytest.mark.parametrize(
    ("table", "edit", "message"),
    [
        ("scene", lambda r: r.pop(), "scenes not in"),
        ("sample", lambda r: _set(r, "s0-f2", next="nowhere"), "unknown sample nowhere"),
        ("sample", lambda r: _set(r, "s0-f2", next="s0-f1"), "cycle"),
        ("sample", lambda r: _set(r, "s0-f3", timestamp=1), "not increasing"),
        ("sample", lambda r: _set(r, "s0-f1", scene_token="x"), "does not belong"),
        ("sample_data", lambda r: _set(r, "sd-lidar-s1-f4", is_key_frame=False), "s1-f4"),
        ("ego_pose", lambda r: r.pop(), "ego pose"),
    ],
)
def test_load_split_bad_tables(tiny_world, table, edit, message):
    _edit_table(tiny_world, table, edit)
    with pytest.raises(InputError, match=message):
        load_split(tiny_world.dataroot, tiny_world.version, tiny_world.split)


def test_load_split_missing_table_and_version(tiny_world):
    with pytest.raises(InputError, match="version folder"):
        load_split(tiny_world.dataroot, "v9", tiny_world.split)
    (tiny_world.dataroot / tiny_world.version / "sample_data.json").unlink()
    with pytest.raises(InputError, match="sample_data"):
        load_split(tiny_world.dataroot, tiny_world.version, tiny_world.split)


def test_unknown_and_official_splits(tiny_world, monkeypatch):
    with pytest.raises(InputError, match="unknown split 'nope'"):
        load_split(tiny_world.dataroot, tiny_world.version, "nope")
    # Without the devkit, an official split name not in splits.json says how to get it.
    monkeypatch.setitem(sys.modules, "nuscenes.utils.splits", None)
    with pytest.raises(InputError, match=r"easypoly\[nuscenes\]"):
        load_split(tiny_world.dataroot, tiny_world.version, "mini_val")


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"[1]", "expected an object"), (b'{"tiny_val": "x"}', "must be a list"), (b"{", "JSON")],
)
def test_bad_splits_file(tiny_world, content, message):
    (tiny_world.dataroot / tiny_world.version / "splits.json").write_bytes(content)
    with pytest.raises(InputError, match=message):
        load_split(tiny_world.dataroot, tiny_world.version, tiny_world.split)


def test_official_split_from_devkit(tiny_world):
    pytest.importorskip("nuscenes")
    # The devkit's mini_val scenes are not in the tiny dataroot: named in the error.
    with pytest.raises(InputError, match="scene-0103"):
        load_split(tiny_world.dataroot, tiny_world.version, "mini_val")


def test_tables_match_devkit(tiny_world):
    """Sample order, timestamps, ego poses and GT velocities equal what the devkit reads."""
    nuscenes = pytest.importorskip("nuscenes")
    nusc = nuscenes.NuScenes(tiny_world.version, str(tiny_world.dataroot), verbose=False)
    split = load_split(tiny_world.dataroot, tiny_world.version, tiny_world.split)
    gt = load_ground_truth(split)
    for scene in split.scenes:
        token = nusc.get("scene", scene.token)["first_sample_token"]
        for f, expected in enumerate(scene.sample_tokens):
            sample = nusc.get("sample", token)
            assert token == expected
            assert scene.timestamps[f] == pytest.approx(sample["timestamp"] * 1e-6)
            sd = nusc.get("sample_data", sample["data"]["LIDAR_TOP"])
            pose = nusc.get("ego_pose", sd["ego_pose_token"])
            np.testing.assert_allclose(scene.ego_translation[f], pose["translation"])
            frame = gt[token]
            anns = {nusc.get("sample_annotation", a)["instance_token"]: a for a in sample["anns"]}
            for i, inst in enumerate(frame.instance_tokens):
                np.testing.assert_allclose(
                    frame.boxes.velocity[i], nusc.box_velocity(anns[inst])[:2], equal_nan=True
                )
            token = sample["next"]


def test_category_mapping_matches_devkit():
    utils = pytest.importorskip("nuscenes.eval.tracking.utils")
    categories = list(TRACKING_CATEGORIES) + [
        "movable_object.barrier",
        "movable_object.trafficcone",
        "vehicle.construction",
        "vehicle.emergency.police",
        "static_object.bicycle_rack",
        "animal",
        "human.pedestrian.stroller",
    ]
    for category in categories:
        assert TRACKING_CATEGORIES.get(category) == utils.category_to_tracking_name(category)


# --------------------------------------------------------------------------- detections


def _record(token, name="car", **fields):
    record = {
        "sample_token": token,
        "translation": [1.0, 2.0, 0.5],
        "size": [1.8, 4.0, 1.5],
        "rotation": [math.cos(0.2), 0.0, 0.0, math.sin(0.2)],
        "velocity": [1.0, -0.5],
        "detection_name": name,
        "detection_score": 0.7,
        "attribute_name": "",
    }
    record.update(fields)
    return record


def _write(path: Path, obj) -> Path:
    path.write_text(json.dumps(obj))  # the stdlib writes NaN/Infinity literals
    return path


@pytest.fixture
def split(tiny_world):
    return load_split(tiny_world.dataroot, tiny_world.version, tiny_world.split)


def test_read_detections(tmp_path, split):
    results = {
        "s0-f0": [_record("s0-f0"), _record("s0-f0", "barrier"), _record("s0-f0", "pedestrian")],
        "s0-f1": [_record("s0-f1", "traffic_cone"), _record("s0-f1", "construction_vehicle")],
        "s1-f3": [_record("s1-f3", "truck", detection_score=0.25)],
    }
    meta = {"use_lidar": True}
    path = _write(tmp_path / "d.json", {"meta": meta, "results": results})
    with pytest.warns(InputWarning, match="9 of the 12 samples of split 'tiny_val' have no entry"):
        dets = read_detections(path, split)
    assert set(dets.by_sample) == set(split.sample_tokens)
    assert dets.dropped == {"barrier": 1, "construction_vehicle": 1, "traffic_cone": 1}
    assert dets.meta == meta
    boxes = dets.by_sample["s0-f0"]
    assert boxes.class_names() == ["car", "pedestrian"]
    np.testing.assert_allclose(boxes.yaw, 0.4)
    np.testing.assert_allclose(boxes.center[0], [1.0, 2.0, 0.5])
    np.testing.assert_allclose(boxes.velocity[0], [1.0, -0.5])
    assert len(dets.by_sample["s0-f1"]) == 0 and len(dets.by_sample["s0-f2"]) == 0
    assert dets.by_sample["s1-f3"].score.tolist() == [0.25]
    assert dets.by_sample["s1-f3"].label.tolist() == [CLASS_ID["truck"]]


BAD_RECORDS = [
    ({"translation": None}, "'translation' must be a list"),
    ({"size": [1.0, 2.0]}, "'size' must be a list of 3"),
    ({"translation": [1.0, float("nan"), 0.0]}, "non-finite"),
    ({"velocity": [float("inf"), 0.0]}, "non-finite"),
    ({"translation": [1.0, "2", 0.0]}, "non-numeric"),
    ({"size": [1.0, 0.0, 1.0]}, "positive"),
    ({"size": [1.0, -2.0, 1.0]}, "positive"),
    ({"rotation": [0.0, 0.0, 0.0, 0.0]}, "zero norm"),
    ({"detection_name": "spaceship"}, "unknown detection_name 'spaceship'"),
    ({"detection_score": float("nan")}, "detection_score"),
    ({"detection_score": "high"}, "detection_score"),
    ({"detection_score": True}, "detection_score"),
    ({"translation": [1.0, True, 0.0]}, "non-numeric"),
    ({"rotation": [1, 0, False, 0]}, "non-numeric"),
    ({"velocity": [1.0, 10**400]}, "non-finite"),
    ({"size": 3.0}, "'size' must be a list"),
    ({"size": "abc"}, "'size' must be a list"),
    ({"detection_name": ["car"]}, "unknown detection_name"),
    ({"sample_token": "s0-f2"}, "differs from its key"),
]


@pytest.mark.parametrize(("fields", "message"), BAD_RECORDS)
def test_read_detections_bad_record(tmp_path, split, fields, message):
    results = {"s0-f1": [_record("s0-f1")], "s1-f4": [_record("s1-f4"), _record("s1-f4", **fields)]}
    path = _write(tmp_path / "d.json", {"meta": {}, "results": results})
    with pytest.raises(InputError, match=message) as error:
        read_detections(path, split)
    assert "sample s1-f4 record 1" in str(error.value) and str(path) in str(error.value)


@pytest.mark.parametrize(
    "field",
    [
        "sample_token",
        "translation",
        "size",
        "rotation",
        "velocity",
        "detection_name",
        "detection_score",
    ],
)
def test_read_detections_missing_field(tmp_path, split, field):
    record = _record("s0-f3")
    del record[field]
    path = _write(tmp_path / "d.json", {"meta": {}, "results": {"s0-f3": [record]}})
    with pytest.raises(InputError, match=f"sample s0-f3 record 0: missing field '{field}'"):
        read_detections(path, split)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ([], "JSON object"),
        ({"results": {}}, "'meta'"),
        ({"meta": {}}, "'results'"),
        ({"meta": [], "results": {}}, "'meta' must be an object"),
        ({"meta": {}, "results": []}, "'results' must be an object"),
        ({"meta": {}, "results": {"s0-f0": {}}}, r"results\['s0-f0'\] must be a list"),
        ({"meta": {}, "results": {"s0-f0": [3]}}, "sample s0-f0 record 0: expected an object"),
    ],
)
def test_read_detections_bad_structure(tmp_path, split, content, message):
    with pytest.raises(InputError, match=message):
        read_detections(_write(tmp_path / "d.json", content), split)


def test_read_detections_foreign_sample_and_bad_file(tmp_path, split):
    path = _write(tmp_path / "d.json", {"meta": {}, "results": {"other": [_record("other")]}})
    with pytest.raises(InputError, match="sample other is not in split 'tiny_val'"):
        read_detections(path, split)
    with pytest.warns(InputWarning, match="12 of the 12 samples"):
        dets = read_detections(path, split, ignore_other_samples=True)
    assert sum(map(len, dets.by_sample.values())) == 0
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(InputError, match="invalid JSON"):
        read_detections(tmp_path / "bad.json", split)
    with pytest.raises(InputError, match="file not found"):
        read_detections(tmp_path / "absent.json", split)


# --------------------------------------------------------------------------- submissions


def _tracks(n, labels=None, ids=None, score=None, center=None):
    rng = np.random.default_rng(n)
    boxes = Boxes.from_arrays(
        center=rng.normal(size=(n, 3)) * 10,
        size=rng.uniform(0.5, 5, (n, 3)),
        yaw=rng.uniform(-np.pi, np.pi, n),
        velocity=rng.normal(size=(n, 2)),
        score=rng.uniform(size=n),
        label=np.full(n, CLASS_ID["car"]) if labels is None else labels,
    )
    # given values go in unchecked (from_arrays rejects NaN): the writer's checks are tested
    if score is not None:
        boxes = boxes.replace(score=np.asarray(score, dtype=np.float64))
    if center is not None:
        boxes = boxes.replace(center=np.asarray(center, dtype=np.float64))
    return TrackBoxes(boxes, np.arange(n) if ids is None else ids)


def test_write_submission_round_trip(tmp_path, split):
    tracks = {"s0-f0": _tracks(3), "s1-f5": _tracks(2, labels=np.array([4, 6]), ids=[7, 0])}
    config = {"preset": "easypoly", "nms": {"car": np.float64(0.08)}, "classes": ("car", "bus")}
    path = write_submission(tmp_path / "out" / "tracks.json", split, tracks, config=config)
    data = orjson.loads(path.read_bytes())
    assert list(data["results"]) == split.sample_tokens  # every sample, in split order
    assert data["meta"]["use_lidar"] is True
    record = data["results"]["s1-f5"][0]
    assert record["tracking_id"] == "7" and record["tracking_name"] == "pedestrian"
    assert len(record["velocity"]) == 2 and len(record["rotation"]) == 4
    assert yaml.safe_load(config_path_for(path).read_text()) == {
        "preset": "easypoly",
        "nms": {"car": 0.08},
        "classes": ["car", "bus"],
    }
    assert config_path_for(path).name == "tracks.config.yaml"

    back = read_submission(path, split)
    for token, expected in tracks.items():
        got = back.by_sample[token]
        for name in ("center", "size", "yaw", "velocity", "score", "label"):
            np.testing.assert_allclose(getattr(got.boxes, name), getattr(expected.boxes, name))
        assert [back.id_names[i] for i in got.ids] == [str(i) for i in expected.ids]
    assert len(back.by_sample["s0-f1"]) == 0


def test_write_submission_keeps_highest_scores(tmp_path, split):
    score = np.linspace(0.0, 1.0, 600)[np.random.default_rng(0).permutation(600)]
    with pytest.warns(InputWarning, match="1 samples have more than 500 .* 100 boxes left out"):
        path = write_submission(tmp_path / "t.json", split, {"s0-f0": _tracks(600, score=score)})
    records = orjson.loads(path.read_bytes())["results"]["s0-f0"]
    assert len(records) == 500
    assert min(r["tracking_score"] for r in records) == pytest.approx(np.sort(score)[100])


@pytest.mark.parametrize(
    ("tracks", "message"),
    [
        ({"s0-f2": _tracks(3, ids=[1, 2, 1])}, "sample s0-f2: tracking id 1 appears 2 times"),
        ({"s0-f2": _tracks(2, labels=np.array([2, 7]))}, "row 1 .*'cyclist' is not a nuScenes"),
        ({"s0-f2": _tracks(2, score=np.array([0.5, np.nan]))}, "sample s0-f2 track row 1.*NaN"),
        ({"s0-f2": _tracks(2, center=np.array([[0, 0, 0], [0, np.inf, 0]]))}, "row 1.*inf"),
        ({"nowhere": _tracks(1)}, "sample nowhere, which is not in split"),
    ],
)
def test_write_submission_errors_leave_old_file(tmp_path, split, tracks, message):
    out = tmp_path / "out"
    out.mkdir()
    (out / "t.json").write_text("previous")
    with pytest.raises(InputError, match=message):
        write_submission(out / "t.json", split, tracks, config={"a": 1})
    assert (out / "t.json").read_text() == "previous"
    assert sorted(p.name for p in out.iterdir()) == ["t.json"]


def test_write_submission_atomic_on_io_failure(tmp_path, split, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    path = out / "t.json"
    path.write_text("previous")

    def fail(*args):
        raise OSError("disk full")

    monkeypatch.setattr("easypoly.io_utils.os.replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_submission(path, split, {"s0-f0": _tracks(4)})
    assert path.read_text() == "previous"
    assert sorted(p.name for p in out.iterdir()) == ["t.json"]


def _submission_file(tmp_path, split, edit):
    path = write_submission(tmp_path / "t.json", split, {"s0-f1": _tracks(3)})
    data = orjson.loads(path.read_bytes())
    edit(data["results"])
    return _write(path, data)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r.pop("s1-f2"), "sample s1-f2 of split 'tiny_val' is missing"),
        (lambda r: r.update(other=[]), "sample other is not in split"),
        (lambda r: r["s0-f1"][2].update(tracking_id="0"), "record 2: tracking_id '0' appears"),
        (
            lambda r: r["s0-f1"][1].update(tracking_name="barrier"),
            "record 1: unknown tracking_name",
        ),
        (lambda r: r["s0-f1"][0].pop("tracking_id"), "record 0: bad tracking_id"),
        (lambda r: r["s0-f1"][0].update(tracking_score=None), "record 0: 'tracking_score'"),
        (lambda r: r.update({"s0-f3": r["s0-f1"] * 200}), "sample s0-f3 has 600 boxes"),
    ],
)
def test_read_submission_errors(tmp_path, split, edit, message):
    with pytest.raises(InputError, match=message):
        read_submission(_submission_file(tmp_path, split, edit), split)


def test_submission_from_ground_truth(tiny_world, split):
    tracks = submission_from_ground_truth(tiny_world.dataroot, tiny_world.version, split)
    assert list(tracks) == split.sample_tokens
    first = tracks["s0-f0"]
    # car, car, pedestrian, truck, bicycle; the barrier is not a tracking class.
    assert first.boxes.class_names() == ["car", "car", "pedestrian", "truck", "bicycle"]
    assert first.ids.tolist() == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(first.boxes.velocity[0], [3.0, 0.0])  # one-sided difference
    np.testing.assert_allclose(tracks["s0-f3"].boxes.velocity[0], [3.0, 0.0])  # centred
    # The second car has no points at frame 2: dropped there (the eval removes it from the GT).
    assert 1 not in tracks["s0-f2"].ids and 1 in tracks["s0-f3"].ids
    every = submission_from_ground_truth(
        tiny_world.dataroot, tiny_world.version, tiny_world.split, visible_only=False
    )
    assert 1 in every["s0-f2"].ids
    assert tracks["s1-f0"].ids.min() == 5  # ids are unique across scenes
    gt = load_ground_truth(split)
    assert gt["s1-f0"].bike_racks.shape == (1, 7) and gt["s0-f0"].bike_racks.shape == (0, 7)
    assert gt["s0-f2"].num_pts.tolist() == [20, 0, 20, 20, 20]


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(0, 8),
    seed=st.integers(0, 2**31),
    token_index=st.integers(0, 11),
)
def test_round_trip_property(shared_tiny_world, n, seed, token_index):
    """write_submission -> read_submission keeps every box, class, score and id."""
    world = shared_tiny_world
    split = load_split(world.dataroot, world.version, world.split)
    rng = np.random.default_rng(seed)
    token = split.sample_tokens[token_index]
    expected = TrackBoxes(
        Boxes.from_arrays(
            center=rng.normal(size=(n, 3)) * 50,
            size=rng.uniform(0.1, 10, (n, 3)),
            yaw=rng.uniform(-np.pi, np.pi, n),
            velocity=rng.normal(size=(n, 2)) * 5,
            score=rng.uniform(size=n),
            label=rng.integers(0, 7, n),
        ),
        rng.choice(10**6, n, replace=False),
    )
    path = write_submission(world.dataroot / "prop.json", split, {token: expected})
    back = read_submission(path, split)
    got = back.by_sample[token]
    assert len(got) == n
    for name in ("center", "size", "velocity", "score", "label"):
        np.testing.assert_allclose(getattr(got.boxes, name), getattr(expected.boxes, name))
    np.testing.assert_allclose(np.cos(got.boxes.yaw - expected.boxes.yaw), 1.0)
    assert [int(back.id_names[i]) for i in got.ids] == expected.ids.tolist()


def test_reads_a_simulated_world(tmp_path):
    from easypoly.sim import simulate_world

    world = simulate_world(tmp_path / "sim", scenes=2, samples=6, seed=3)
    split = load_split(world.dataroot, world.version, world.split)
    assert len(split.scenes) == 2 and all(len(s) == 6 for s in split.scenes)
    assert all(np.all(np.diff(s.timestamps) == pytest.approx(0.5)) for s in split.scenes)
    dets = read_detections(world.detections_path, split)
    assert list(dets.by_sample) == split.sample_tokens
    assert sum(map(len, dets.by_sample.values())) > 0
    assert all(name not in NUSCENES_TRACKING_CLASSES for name in dets.dropped)
    labels = np.concatenate([b.label for b in dets.by_sample.values()])
    assert set(labels.tolist()) <= {CLASS_ID[n] for n in NUSCENES_TRACKING_CLASSES}
    perfect = submission_from_ground_truth(world.dataroot, world.version, split)
    path = write_submission(tmp_path / "perfect.json", split, perfect)
    back = read_submission(path, split)
    assert sum(map(len, back.by_sample.values())) == sum(map(len, perfect.values())) > 0


# --------------------------------------------------------------------------- large files
# The readers validate whole columns at once (in chunks of a few thousand records) and look for
# the offending record only when a check fails; these files span several chunks.


def _big_results(split, per_sample=400, seed=0):
    """``per_sample`` random detection records for every sample of ``split`` (all classes)."""
    rng = np.random.default_rng(seed)
    classes = ["car", "barrier", "pedestrian", "traffic_cone", "truck", "bus", "bicycle"]
    results = {}
    for token in split.sample_tokens:
        yaw = rng.uniform(-np.pi, np.pi, per_sample)
        results[token] = [
            _record(
                token,
                classes[int(rng.integers(len(classes)))],
                translation=rng.normal(size=3).tolist(),
                size=rng.uniform(0.5, 5.0, 3).tolist(),
                rotation=[math.cos(y / 2), 0.0, 0.0, math.sin(y / 2)],
                velocity=rng.normal(size=2).tolist(),
                detection_score=float(rng.uniform()),
            )
            for y in yaw.tolist()
        ]
    return results


def test_read_detections_large_file_matches_per_record_oracle(tmp_path, split):
    results = _big_results(split)
    results[split.sample_tokens[3]] = []  # an empty sample
    results[split.sample_tokens[5]][7]["translation"] = [1, 2, 3]  # integers are numbers
    path = tmp_path / "d.json"
    path.write_bytes(orjson.dumps({"meta": {"use_lidar": True}, "results": results}))
    dets = read_detections(path, split)
    dropped: dict[str, int] = {}
    for token in split.sample_tokens:
        records = results[token]
        for r in records:
            if r["detection_name"] not in NUSCENES_TRACKING_CLASSES:
                dropped[r["detection_name"]] = dropped.get(r["detection_name"], 0) + 1
        kept = [r for r in records if r["detection_name"] in NUSCENES_TRACKING_CLASSES]
        got = dets.by_sample[token]
        assert len(got) == len(kept)
        if not kept:
            continue
        expected = Boxes.from_nuscenes(
            translation=np.array([r["translation"] for r in kept], dtype=float),
            size=np.array([r["size"] for r in kept]),
            rotation=np.array([r["rotation"] for r in kept]),
            velocity=np.array([r["velocity"] for r in kept]),
            score=np.array([r["detection_score"] for r in kept]),
            label=np.array([CLASS_ID[r["detection_name"]] for r in kept]),
        )
        for name in ("center", "size", "yaw", "velocity", "score", "label"):
            np.testing.assert_array_equal(getattr(got, name), getattr(expected, name))
    assert dets.dropped == dict(sorted(dropped.items()))


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"size": [1.0, -2.0, 1.0]}, "positive"),  # a value check, found from the columns
        ({"detection_name": "spaceship"}, "unknown detection_name"),
        ({"sample_token": "s0-f0"}, "differs from its key"),
        ({"translation": [1.0, "2", 0.0]}, "non-numeric"),  # a structure check
        ({"velocity": [0.0, False]}, "non-numeric"),
    ],
)
def test_read_detections_error_in_the_middle_of_a_large_file(tmp_path, split, fields, message):
    results = _big_results(split)
    token = split.sample_tokens[7]  # after about 2,800 records: not in the first chunk
    results[token][123].update(fields)
    results[split.sample_tokens[9]][5].update(size=[0.0, 1.0, 1.0])  # a later error
    path = tmp_path / "d.json"
    path.write_bytes(orjson.dumps({"meta": {}, "results": results}))
    with pytest.raises(InputError, match=message) as error:
        read_detections(path, split)
    assert f"sample {token} record 123:" in str(error.value) and str(path) in str(error.value)


def test_read_detections_error_before_a_foreign_sample(tmp_path, split):
    results = _big_results(split, per_sample=50)
    results[split.sample_tokens[2]][4]["size"] = [1.0, 0.0, 1.0]
    results["other"] = [_record("other")]
    path = tmp_path / "d.json"
    path.write_bytes(orjson.dumps({"meta": {}, "results": results}))
    with pytest.raises(InputError, match=f"sample {split.sample_tokens[2]} record 4: 'size'"):
        read_detections(path, split)
    with pytest.raises(InputError, match=f"sample {split.sample_tokens[2]} record 4: 'size'"):
        read_detections(path, split, ignore_other_samples=True)


def _oracle_submission(split, tracks, max_boxes=500):
    """The submission as one dict record per box (what the writer must produce)."""
    results = {}
    for token in split.sample_tokens:
        t = tracks.get(token, TrackBoxes.empty())
        if len(t) > max_boxes:
            t = t.take(np.sort(np.argsort(-t.boxes.score, kind="stable")[:max_boxes]))
        b = t.boxes
        results[token] = [
            {
                "sample_token": token,
                "translation": b.center[i].tolist(),
                "size": b.size[i].tolist(),
                "rotation": b.rotation_quaternion()[i].tolist(),
                "velocity": b.velocity[i].tolist(),
                "tracking_id": str(int(t.ids[i])),
                "tracking_name": b.class_names()[i],
                "tracking_score": float(b.score[i]),
            }
            for i in range(len(t))
        ]
    return results


def _many_tracks(split, seed=0):
    rng = np.random.default_rng(seed)
    tracks = {}
    for k, token in enumerate(split.sample_tokens):
        n = [0, 1, 700, 300][k % 4]  # empty, one box, truncated to 500, many
        tracks[token] = TrackBoxes(
            Boxes.from_arrays(
                center=rng.normal(size=(n, 3)) * 100,
                size=rng.uniform(0.1, 10, (n, 3)),
                yaw=rng.uniform(-np.pi, np.pi, n),
                velocity=rng.normal(size=(n, 2)) * 5,
                score=rng.uniform(size=n).round(2),  # ties in the truncation
                label=rng.choice([CLASS_ID[c] for c in NUSCENES_TRACKING_CLASSES], n),
            ),
            rng.choice(10**9, n, replace=False) - 10**8,  # some negative ids
        )
    del tracks[split.sample_tokens[1]]  # absent: written as an empty list
    return tracks


def test_write_submission_matches_oracle_bytes(tmp_path, split):
    tracks = _many_tracks(split)
    meta = {"use_lidar": True, "note": "ünïcode"}
    with pytest.warns(InputWarning, match="3 samples have more than 500"):
        path = write_submission(tmp_path / "t.json", split, tracks, meta=meta)
    expected = {"meta": meta, "results": _oracle_submission(split, tracks)}
    assert path.read_bytes() == orjson.dumps(expected)
    back = read_submission(path, split)
    for token, t in tracks.items():
        got = back.by_sample[token]
        assert len(got) == min(len(t), 500)
        assert {back.id_names[i] for i in got.ids} <= {str(i) for i in t.ids.tolist()}
    empty = write_submission(tmp_path / "e.json", split, {})
    assert orjson.loads(empty.read_bytes())["results"] == {t: [] for t in split.sample_tokens}


@pytest.mark.parametrize(
    ("row", "field", "value", "message"),
    [
        (17, "score", np.nan, "track row 17 .*NaN or inf"),
        (250, "size", -1.0, "track row 250 .*non-positive size"),
        (3, "label", CLASS_ID["cyclist"], "track row 3 .*'cyclist'"),
        (40, "ids", None, "tracking id .* appears 2 times"),
    ],
)
def test_write_submission_error_in_the_middle(tmp_path, split, row, field, value, message):
    tracks = _many_tracks(split)
    token = split.sample_tokens[6]  # 700 boxes, after several samples of boxes
    t = tracks[token]
    if field == "ids":
        ids = t.ids.copy()
        ids[row] = ids[row + 1]
        tracks[token] = TrackBoxes(t.boxes, ids)
    else:
        array = getattr(t.boxes, field).copy()
        array[row] = value
        tracks[token] = TrackBoxes(t.boxes.replace(**{field: array}), t.ids)
    later = tracks[split.sample_tokens[10]]
    tracks[split.sample_tokens[10]] = TrackBoxes(
        later.boxes.replace(score=np.full(len(later), np.inf)), later.ids
    )
    with pytest.raises(InputError, match=f"sample {token}[: ].*{message}"):
        write_submission(tmp_path / "t.json", split, tracks)
    assert not (tmp_path / "t.json").exists()


def test_read_submission_large_file_ids_and_errors(tmp_path, split):
    tracks = {t: v for t, v in _many_tracks(split).items() if len(v) <= 500}
    path = write_submission(tmp_path / "t.json", split, tracks)
    data = orjson.loads(path.read_bytes())
    token = split.sample_tokens[7]
    for record in data["results"][token]:
        record["tracking_id"] = int(record["tracking_id"])  # integer ids are accepted
    path.write_bytes(orjson.dumps(data))
    back = read_submission(path, split)
    first_seen = list(
        dict.fromkeys(
            str(r["tracking_id"]) for t in split.sample_tokens for r in data["results"][t]
        )
    )
    assert back.id_names == first_seen
    for t, v in tracks.items():
        assert [back.id_names[i] for i in back.by_sample[t].ids] == [str(i) for i in v.ids]
        np.testing.assert_allclose(back.by_sample[t].boxes.center, v.boxes.center)

    records = data["results"][token]
    records[200]["tracking_id"] = records[100]["tracking_id"]
    data["results"][split.sample_tokens[11]][0]["tracking_name"] = "barrier"  # a later error
    path.write_bytes(orjson.dumps(data))
    with pytest.raises(InputError, match=f"sample {token} record 200: tracking_id .* twice"):
        read_submission(path, split)
    records[200]["tracking_id"] = True
    path.write_bytes(orjson.dumps(data))
    with pytest.raises(InputError, match=f"sample {token} record 200: bad tracking_id True"):
        read_submission(path, split)
