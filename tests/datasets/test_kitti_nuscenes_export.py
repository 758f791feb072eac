"""KITTI tracking -> nuScenes-format benchmark: layout, ground truth, detection levels, devkit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from shared_data import KITTI, needs_kitti

from easypoly.boxes import Boxes, quaternion_from_yaw, yaw_from_quaternion
from easypoly.classes import class_id
from easypoly.cli import main
from easypoly.datasets.kitti import camera_to_ground, read_seqmap
from easypoly.datasets.kitti.camera_view import HALF_FOV_DEG, in_camera_view
from easypoly.datasets.kitti.files import KittiObjects
from easypoly.datasets.kitti.nuscenes_export import export_benchmark
from easypoly.datasets.kitti.nuscenes_layout import scene_chunks, scene_layout
from easypoly.datasets.kitti.nuscenes_levels import CAMERA_HALF_FOV, HARD, perturb_detections
from easypoly.datasets.kitti.nuscenes_truth import (
    LIDAR_ELEVATION,
    LIDAR_HORIZONTAL_RES,
    LIDAR_VERTICAL_RES,
    OCCLUSION_FACTOR,
    TRUNCATION_FACTOR,
    key_frame_velocity,
    labels_to_truth,
    lidar_points,
)
from easypoly.datasets.nuscenes.submission import DEFAULT_META
from easypoly.errors import InputError
from easypoly.eval.nuscenes.fast import evaluate_fast
from easypoly.sim.detector import DETECTION_NAMES, SimDetections
from easypoly.sim.truth import CATEGORIES

#: The benchmark's tracker settings (PointRCNN gives no velocity).
FASTPOLY = (
    "--config fastpoly --set motion.measure_velocity=false --set classes=[bicycle,car,pedestrian]"
)
TRACKING_NAME = {
    "vehicle.car": "car",
    "human.pedestrian.adult": "pedestrian",
    "vehicle.bicycle": "bicycle",
}


def _label(frame, tid, typ, x, z, *, trunc=0, occ=0, y=1.6, hwl=(1.5, 1.6, 3.9), ry=0.3) -> str:
    """A label_02 row: camera x (right), z (forward), y (down) of the bottom centre."""
    h, w, l = hwl
    return f"{frame} {tid} {typ} {trunc} {occ} 0 0 0 10 10 {h} {w} {l} {x} {y} {z} {ry}"


def _det(frame, type_id, logit, x, z, *, y=1.6, hwl=(1.5, 1.6, 3.9), ry=0.3) -> str:
    """A PointRCNN CSV row."""
    h, w, l = hwl
    return f"{frame},{type_id},0,0,10,10,{logit},{h},{w},{l},{x},{y},{z},{ry},0"


def _write_kitti(root: Path, sequences: dict[str, tuple[int, list[str], list[str]]]) -> dict:
    """Write label_02/, det/{Car,Pedestrian,Cyclist}/ and a seqmap; return their paths.

    ``sequences``: name -> (frames, label rows, detection rows); detection rows go to Car/
    (type ids are per row, the reader does not care about the folder).
    """
    (root / "label_02").mkdir(parents=True)
    for t in ("Car", "Pedestrian", "Cyclist"):
        (root / "det" / t).mkdir(parents=True)
    lines = []
    for seq, (n, labels, dets) in sequences.items():
        (root / "label_02" / f"{seq}.txt").write_text("\n".join(labels) + "\n")
        (root / "det" / "Car" / f"{seq}.txt").write_text("\n".join(dets) + "\n")
        lines.append(f"{seq} empty 000000 {n:06d}")
    (root / "mini.seqmap").write_text("\n".join(lines) + "\n")
    return {
        "labels": root / "label_02",
        "detections": root / "det",
        "seqmap": root / "mini.seqmap",
    }


def _tables(dataroot: Path, version: str = "v1.0-kitti") -> dict[str, list]:
    return {p.stem: json.loads(p.read_text()) for p in (dataroot / version).glob("*.json")}


def _track_and_eval(dataroot: Path, split: str, detections: Path, out: Path) -> int:
    """``easypoly track`` with :data:`FASTPOLY`, then ``easypoly eval``; the last exit status."""
    common = ["--dataroot", str(dataroot), "--version", "v1.0-kitti", "--split", split]
    track = ["track", *common, "--detections", str(detections), "--out", str(out)]
    status = main([*track, *FASTPOLY.split(), "--workers", "1", "--quiet"])
    return status or main(["eval", *common, "--results", str(out)])


@pytest.fixture()
def tiny(tmp_path: Path) -> dict:
    """Two sequences: every class and dropped type, PointRCNN rows on some key frames."""
    moving_car = [_label(f, 0, "Car", 1.0, 10.0 + 0.5 * f) for f in range(23)]  # 5 m/s
    labels = moving_car + [
        _label(0, 1, "Van", -3.0, 15.0, hwl=(2.0, 1.9, 5.0)),
        _label(0, 2, "Pedestrian", 2.0, 8.0, hwl=(1.7, 0.6, 0.8), occ=1),
        _label(5, 2, "Pedestrian", 2.1, 8.0, hwl=(1.7, 0.6, 0.8), occ=2, trunc=1),
        _label(0, 3, "Person", 4.0, 9.0, hwl=(1.2, 0.6, 0.8)),
        _label(0, 4, "Cyclist", -2.0, 12.0, hwl=(1.7, 0.6, 1.8)),
        _label(0, 5, "Truck", 5.0, 30.0),
        _label(0, 6, "Tram", 5.0, 40.0),
        _label(0, 7, "Misc", 5.0, 20.0),
        "0 -1 DontCare -1 -1 -10 1 1 5 5 -1000 -1000 -1000 -10 -1 -1 -1",
        _label(10, 8, "Car", 0.0, 30.0, occ=3),
    ]
    dets = [_det(f, 2, 3.0, 1.0, 10.0 + 0.5 * f) for f in range(0, 23, 5)] + [
        _det(0, 1, -0.5, 2.0, 8.0, hwl=(1.7, 0.6, 0.8)),
        _det(0, 3, 1.0, -2.0, 12.0, hwl=(1.7, 0.6, 1.8)),
        _det(3, 2, 5.0, 0.0, 20.0),  # not a key frame at 2 Hz
    ]
    other = [_label(f, 0, "Car", -1.0, 20.0 - 0.3 * f) for f in range(0, 12)]
    return _write_kitti(tmp_path / "kitti", {"0000": (23, labels, dets), "0003": (12, other, [])})


def _export(tiny: dict, out: Path, **kwargs):
    return export_benchmark(
        tiny["labels"], tiny["seqmap"], out, detections_dir=tiny["detections"], **kwargs
    )


def test_scene_chunks_merge_a_short_last_chunk() -> None:
    assert scene_chunks(100, 40) == [(0, 40), (40, 40), (80, 20)]
    assert scene_chunks(90, 40) == [(0, 40), (40, 40), (80, 10)]
    assert scene_chunks(89, 40) == [(0, 40), (40, 49)]
    assert scene_chunks(7, 40) == [(0, 7)]
    layout = scene_layout([("0001", 447), ("0012", 78)], rate=2, scene_samples=40)
    assert layout.names == ("kitti-0001-00", "kitti-0001-01", "kitti-0001-02", "kitti-0012-00")
    assert layout.samples.tolist() == [40, 40, 10, 16]
    assert layout.frames(1)[:3].tolist() == [200, 205, 210] and layout.frames(2)[-1] == 445
    assert layout.key_dt == 0.5 and scene_layout([("0001", 447)], rate=10).key_dt == 0.1
    shifted = scene_layout([("0001", 447), ("0012", 78)], rate=2, scene_samples=40, phase=1)
    assert shifted.samples.tolist() == [40, 40, 10, 16]  # frames 1, 6, ..., 446
    assert shifted.frames(1)[:2].tolist() == [201, 206] and shifted.frames(2)[-1] == 446
    on_key, scene, key = shifted.locate("0001", np.array([0, 1, 6, 201, 446]))
    assert on_key.tolist() == [False, True, True, True, True]
    assert scene.tolist() == [0, 0, 1, 2] and key.tolist() == [0, 1, 0, 9]
    # With phase 4 the last 9 key frames (< 40 / 4) join the second scene.
    assert scene_layout([("0001", 447)], rate=2, phase=4).samples.tolist() == [40, 49]
    with pytest.raises(InputError, match="phase must be"):
        scene_layout([("0001", 447)], rate=2, phase=5)


@pytest.mark.parametrize(
    ("rate", "phase", "frames", "dt_us"),
    [
        (2, 0, [0, 5, 10, 15, 20], 500_000),
        (2, 3, [3, 8, 13, 18], 500_000),
        (10, 0, list(range(23)), 100_000),
    ],
)
def test_key_frames(
    tiny: dict, tmp_path: Path, rate: int, phase: int, frames: list[int], dt_us: int
) -> None:
    summary = _export(tiny, tmp_path / "out", rate=rate, phase=phase, levels=("clean",))
    t = _tables(tmp_path / "out")
    scene = next(s for s in t["scene"] if s["name"] == "kitti-0000-00")
    samples = [s for s in t["sample"] if s["scene_token"] == scene["token"]]
    assert scene["nbr_samples"] == len(samples) == len(frames)
    assert np.all(np.diff([s["timestamp"] for s in samples]) == dt_us)
    # The moving car (track 0) is annotated at exactly these frames, 0.5 m per KITTI frame.
    inst = {a["instance_token"] for a in t["sample_annotation"]}
    car0 = [
        a
        for a in t["sample_annotation"]
        if a["sample_token"] in {s["token"] for s in samples}
        and abs(a["translation"][1] + 1.0) < 1e-9
    ]
    assert sorted(a["translation"][0] for a in car0) == pytest.approx(
        [10.0 + 0.5 * f for f in frames]
    )
    assert len(inst) == len(t["instance"])
    assert summary.samples == len(t["sample"]) and summary.split == "kitti_mini"
    # Detections cover every sample; the frame-3 PointRCNN box exists only where frame 3 is a
    # key frame, the other PointRCNN boxes (frames 0, 5, ..., 20) only at phase 0.
    results = json.loads((tmp_path / "out" / "detections_clean.json").read_text())
    assert set(results["results"]) == {s["token"] for s in t["sample"]}
    scores = [b["detection_score"] for boxes in results["results"].values() for b in boxes]
    assert (1 / (1 + np.exp(-5.0)) in scores) == (3 in frames)
    assert (1 / (1 + np.exp(-3.0)) in scores) == (phase == 0)
    assert results["meta"]["kitti_export"]["phase"] == phase


def test_scene_chunking_splits_instances(tiny: dict, tmp_path: Path) -> None:
    _export(tiny, tmp_path / "out", rate=10, scene_samples=8, levels=("clean",))
    t = _tables(tmp_path / "out")
    # 23 frames -> 8 + 8 + 7; 12 frames -> 8 + 4 (4 >= 8 / 4: own scene).
    names = {s["name"]: s["nbr_samples"] for s in t["scene"]}
    assert names == {
        "kitti-0000-00": 8,
        "kitti-0000-01": 8,
        "kitti-0000-02": 7,
        "kitti-0003-00": 8,
        "kitti-0003-01": 4,
    }
    assert json.loads((tmp_path / "out" / "v1.0-kitti" / "splits.json").read_text()) == {
        "kitti_mini": list(names)
    }
    scene_of = {s["token"]: s["scene_token"] for s in t["sample"]}
    ann = {a["token"]: a for a in t["sample_annotation"]}
    for inst in t["instance"]:
        tok, scenes = inst["first_annotation_token"], set()
        while tok:
            scenes.add(scene_of[ann[tok]["sample_token"]])
            tok = ann[tok]["next"]
        assert len(scenes) == 1
    # The moving car of 0000 becomes one instance per scene.
    car0 = [a for a in t["sample_annotation"] if abs(a["translation"][1] + 1.0) < 1e-9]
    assert len({a["instance_token"] for a in car0}) == 3


def test_class_mapping_and_attributes(tiny: dict, tmp_path: Path) -> None:
    _export(tiny, tmp_path / "out", levels=("clean",))
    t = _tables(tmp_path / "out")
    cat = {c["token"]: c["name"] for c in t["category"]}
    attr = {a["token"]: a["name"] for a in t["attribute"]}
    first = {a["token"]: a for a in t["sample_annotation"]}
    found = {}
    for inst in t["instance"]:
        a = first[inst["first_annotation_token"]]
        key = (round(a["translation"][0], 3), round(a["translation"][1], 3))
        found[key] = (cat[inst["category_token"]], [attr[x] for x in a["attribute_tokens"]])
    # Ground frame: x = camera z, y = -camera x.
    assert found[(15.0, 3.0)][0] == "vehicle.car"  # Van
    assert found[(8.0, -2.0)] == ("human.pedestrian.adult", ["pedestrian.standing"])
    assert found[(9.0, -4.0)] == ("human.pedestrian.adult", ["pedestrian.sitting_lying_down"])
    assert found[(12.0, 2.0)] == ("vehicle.bicycle", ["cycle.with_rider"])
    assert found[(10.0, -1.0)] == ("vehicle.car", ["vehicle.moving"])  # 5 m/s
    assert found[(15.0, 3.0)][1] == ["vehicle.parked"]
    # Truck, Tram, Misc and DontCare are dropped; the occluded (level 3) car is kept, 0 points.
    assert len(t["instance"]) == 7
    hidden = [a for a in t["sample_annotation"] if a["translation"][0] == 30.0]
    assert [(a["num_lidar_pts"], a["visibility_token"]) for a in hidden] == [(0, "1")]
    assert all(a["num_radar_pts"] == 0 for a in t["sample_annotation"])


def test_ground_truth_equals_labels_through_camera_to_ground(tiny: dict, tmp_path: Path) -> None:
    _export(tiny, tmp_path / "out", rate=10, levels=("clean",))
    t = _tables(tmp_path / "out")
    rows = [r.split() for r in (tiny["labels"] / "0000.txt").read_text().splitlines()]
    rows = [r for r in rows if r[2] in ("Car", "Van", "Pedestrian", "Person", "Cyclist")]
    f = lambda r, a, b: np.array(r[a:b], dtype=float)  # noqa: E731
    center, size, yaw = camera_to_ground(
        [f(r, 13, 16) for r in rows], [f(r, 10, 13) for r in rows], [float(r[16]) for r in rows]
    )
    written = {tuple(np.round(a["translation"], 3)): a for a in t["sample_annotation"]}
    for c, s, y in zip(center, size, yaw, strict=True):
        a = written[tuple(np.round(c, 3))]
        assert a["translation"] == pytest.approx(c.tolist(), abs=1e-4)
        assert a["size"] == pytest.approx(s.tolist(), abs=1e-4)
        w, _, _, qz = a["rotation"]
        assert 2 * np.arctan2(qz, w) == pytest.approx(y, abs=1e-6)
    poses = t["ego_pose"]
    assert all(
        p["translation"] == [0.0, 0.0, 0.0] and p["rotation"] == [1.0, 0.0, 0.0, 0.0] for p in poses
    )


def test_lidar_points_rule() -> None:
    # A car seen from behind, 20 m ahead: the two near corners bound its azimuth.
    center, size = np.array([[20.0, 0.0, -0.9]]), np.array([[1.8, 4.0, 1.5]])
    height = np.arctan2(-0.15, 20.0) - np.arctan2(-1.65, 20.0)
    width = 2 * np.arctan2(0.9, 18.0)
    base = height / LIDAR_VERTICAL_RES * width / LIDAR_HORIZONTAL_RES
    for occ, trunc in ((0, 0), (1, 0), (2, 1), (3, 0), (0, 2)):
        pts = lidar_points(center, size, [0.0], [occ], [trunc])
        assert pts.tolist() == [
            int(np.floor(base * OCCLUSION_FACTOR[occ] * TRUNCATION_FACTOR[trunc]))
        ]
    assert OCCLUSION_FACTOR[3] == 0.0 and 300 < base < 3000
    # Near boxes: the angular height is clipped to the vertical field of view (bottom -25 deg).
    near = lidar_points([[3.5, 0.0, -0.9]], size, [0.0], [0], [0])
    low = LIDAR_ELEVATION[0]
    assert np.arctan2(-1.65, 3.5) < low
    height = np.arctan2(-0.15, 3.5) - low
    width = 2 * np.arctan2(0.9, 1.5)
    assert near[0] == int(height / LIDAR_VERTICAL_RES * width / LIDAR_HORIZONTAL_RES)
    # Farther boxes get fewer points.
    far = [lidar_points([[r, 0.0, -0.9]], size, [0.0], [0], [0])[0] for r in (10, 20, 40, 80)]
    assert far == sorted(far, reverse=True) and far[-1] > 0


def test_velocity_central_differences() -> None:
    x = np.array([[0.0, 1.0, 4.0, 9.0, 0.0, 5.0]])  # frames 0-3 present, 4 absent, 5 alone
    xy = np.stack([x, np.zeros_like(x)], axis=2)
    present = np.array([[True, True, True, True, False, True]])
    v = key_frame_velocity(xy, present, 0.5)[0, :, 0]
    assert v.tolist() == [2.0, 4.0, 8.0, 10.0, 0.0, 0.0]


def _truth_as_tracks(t: dict[str, list]) -> dict[str, list]:
    """Submission results of the ground truth with points: one track per instance, score 0.9."""
    cat = {c["token"]: c["name"] for c in t["category"]}
    inst = {i["token"]: cat[i["category_token"]] for i in t["instance"]}
    results = {s["token"]: [] for s in t["sample"]}
    for a in t["sample_annotation"]:
        if a["num_lidar_pts"] > 0:
            results[a["sample_token"]].append(
                {
                    **{k: a[k] for k in ("sample_token", "translation", "size", "rotation")},
                    "velocity": [0.0, 0.0],
                    "tracking_id": a["instance_token"],
                    "tracking_name": TRACKING_NAME[inst[a["instance_token"]]],
                    "tracking_score": 0.9,
                }
            )
    return results


def test_ground_truth_as_tracks_scores_amota_one(tiny: dict, tmp_path: Path) -> None:
    summary = _export(tiny, tmp_path / "out", levels=("clean",))
    results = _truth_as_tracks(_tables(tmp_path / "out"))
    path = tmp_path / "gt_tracks.json"
    path.write_text(json.dumps({"meta": DEFAULT_META, "results": results}))
    metrics = evaluate_fast(tmp_path / "out", summary.version, summary.split, path)
    assert metrics["amota"] == pytest.approx(1.0)
    for name in ("car", "pedestrian", "bicycle"):
        assert metrics["label_metrics"]["amota"][name] == pytest.approx(1.0)


def test_crop_view_drops_only_boxes_no_label_can_cover(tiny: dict, tmp_path: Path, capsys):
    """The ground truth as tracks, plus one track coasting beside and one behind the camera
    (where KITTI has no labels): cropped, the extra boxes are gone and AMOTA is 1 again."""
    summary = _export(tiny, tmp_path / "out", levels=("clean",))
    t = _tables(tmp_path / "out")
    pose = {e["token"]: e for e in t["ego_pose"]}
    sample_pose = {d["sample_token"]: pose[d["ego_pose_token"]] for d in t["sample_data"]}
    results = _truth_as_tracks(t)
    for token, boxes in results.items():
        ego = sample_pose[token]
        yaw = yaw_from_quaternion(np.array(ego["rotation"]))[0]
        for name, (ahead, left) in {"beside": (2.0, 9.0), "behind": (-12.0, 1.0)}.items():
            x, y = ego["translation"][0], ego["translation"][1]
            x += ahead * np.cos(yaw) - left * np.sin(yaw)
            y += ahead * np.sin(yaw) + left * np.cos(yaw)
            boxes.append(
                {
                    "sample_token": token, "translation": [x, y, 0.0], "size": [1.9, 4.5, 1.6],
                    "rotation": ego["rotation"], "velocity": [0.0, 0.0], "tracking_id": name,
                    "tracking_name": "car", "tracking_score": 0.95,
                }
            )  # fmt: skip
    path, cropped = tmp_path / "tracks.json", tmp_path / "cropped.json"
    path.write_text(json.dumps({"meta": DEFAULT_META, "results": results}))
    common = ["--dataroot", str(summary.dataroot), "--split", summary.split]
    args = ["kitti", "crop-view", *common, "--results", str(path), "--out", str(cropped)]
    assert main(args) == 0
    n = sum(len(b) for b in results.values())
    assert f"{n - 2 * len(results)} of {n} boxes in the camera's view" in capsys.readouterr().out
    before = evaluate_fast(summary.dataroot, summary.version, summary.split, path)
    after = evaluate_fast(summary.dataroot, summary.version, summary.split, cropped)
    assert before["label_metrics"]["amota"]["car"] < 1.0
    assert after["amota"] == pytest.approx(1.0)


def test_in_camera_view_is_the_wedge_ahead_within_the_half_angle() -> None:
    # ego at (10, 5) heading +y; boxes 1 x 1 m, axis-aligned
    centres = [(10.0, 25.0), (10.0, -5.0), (30.0, 6.0), (28.65, 25.0), (10.5, 4.8)]
    boxes = Boxes.from_arrays(
        center=[[x, y, 0.0] for x, y in centres],
        size=[[1.0, 1.0, 1.0]] * len(centres),
        yaw=[0.0] * len(centres),
        label=[class_id("car")] * len(centres),
    )
    rotation = quaternion_from_yaw(np.array([np.pi / 2]))[0]
    got = in_camera_view(boxes, np.array([10.0, 5.0, 0.0]), rotation)
    # ahead; behind; beside (1 m ahead, 20 m right); 43 deg off but a corner at 41.5 deg;
    # around the camera (a corner ahead and in view)
    assert got.tolist() == [True, False, False, True, True]
    assert in_camera_view(Boxes.empty(), np.zeros(3), rotation).shape == (0,)
    assert HALF_FOV_DEG > np.degrees(CAMERA_HALF_FOV)  # the widest KITTI edge


def test_cli_converts_then_tracks_and_evaluates(tiny: dict, tmp_path: Path, capsys) -> None:
    out = tmp_path / "nus"
    args = [
        "kitti",
        "to-nuscenes",
        "--labels",
        str(tiny["labels"]),
        "--seqmap",
        str(tiny["seqmap"]),
    ]
    args += ["--detections", str(tiny["detections"]), "--out", str(out)]
    assert main([*args, "--split", "mini_kitti"]) == 0
    printed = capsys.readouterr().out
    assert "split mini_kitti" in printed and "detections_hard.json" in printed
    for level in ("clean", "hard", "model"):
        detections = out / f"detections_{level}.json"
        assert _track_and_eval(out, "mini_kitti", detections, tmp_path / f"{level}.json") == 0
    assert main([*args, "--rate", "3"]) == 2
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "p5"), "--phase", "5"]) == 2
    assert "phase must be a KITTI frame in [0, 5)" in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "p2"), "--phase", "2"]) == 0
    meta = json.loads((tmp_path / "p2" / "detections_clean.json").read_text())["meta"]
    assert meta["kitti_export"]["phase"] == 2


def test_input_errors(tiny: dict, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="predefined"):
        _export(tiny, tmp_path / "a", split="val")
    with pytest.raises(InputError, match="rate"):
        _export(tiny, tmp_path / "a", rate=4)
    with pytest.raises(InputError, match="unknown levels"):
        _export(tiny, tmp_path / "a", levels=("easy",))
    with pytest.raises(InputError, match="detections folder"):
        export_benchmark(tiny["labels"], tiny["seqmap"], tmp_path / "a", levels=("hard",))
    path = tiny["labels"] / "0003.txt"
    good = path.read_text()
    for row, message in (
        (_label(3, 9, "Bus", 0.0, 10.0), "data row 13: unknown type"),
        (_label(12, 9, "Car", 0.0, 10.0), "data row 13: frame beyond"),
        (_label(3, 9, "Car", 0.0, 10.0, occ=4), "data row 13: occlusion"),
        (_label(3, 9, "Car", 0.0, 10.0, trunc=0.5), "data row 13: truncation"),
        (_label(3, 0, "Car", 0.0, 10.0), "data row 13: .frame, track id. repeats"),
        (_label(3, 9, "Car", 0, 9) + "\n" + _label(4, 9, "Cyclist", 0, 9), "track 9 has types"),
    ):
        path.write_text(good + row + "\n")
        with pytest.raises(InputError, match=f"{path}.*{message}" if "row" in message else message):
            _export(tiny, tmp_path / "a", levels=("clean",))
    path.unlink()
    with pytest.raises(InputError, match="0003.txt"):
        _export(tiny, tmp_path / "a", levels=("clean",))


def test_hard_is_deterministic_in_the_seed(tiny: dict, tmp_path: Path) -> None:
    files = {}
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        _export(tiny, tmp_path / name, levels=("clean", "hard", "model"), seed=seed)
        files[name] = {
            lv: (tmp_path / name / f"detections_{lv}.json").read_bytes()
            for lv in ("clean", "hard", "model")
        }
    assert files["a"] == files["b"]
    assert files["a"]["clean"] == files["c"]["clean"]
    assert files["a"]["hard"] != files["c"]["hard"] and files["a"]["model"] != files["c"]["model"]


@pytest.fixture(scope="module")
def synthetic_truth():
    """12 scenes x 40 key frames (10 Hz) of cars, pedestrians and cyclists in the camera's view."""
    rng = np.random.default_rng(5)
    rows = []
    kinds = (
        ("Car", (1.5, 1.6, 3.9)),
        ("Pedestrian", (1.7, 0.6, 0.8)),
        ("Cyclist", (1.7, 0.6, 1.8)),
    )
    for tid in range(600):
        typ, hwl = kinds[tid % 3]
        start = int(rng.integers(0, 400))
        frames = np.arange(start, min(start + int(rng.integers(20, 200)), 480))
        r, az = rng.uniform(5.0, 45.0), rng.uniform(-0.6, 0.6)
        x0, z0 = r * np.sin(az), r * np.cos(az)
        for f in frames:
            rows.append((f, tid, typ, x0 + 0.02 * (f - start), z0, hwl))
    n = len(rows)
    objects = KittiObjects(
        frame=np.array([r[0] for r in rows]),
        track_id=np.array([r[1] for r in rows]),
        obj_type=np.array([r[2] for r in rows]),
        truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64),
        alpha=np.zeros(n),
        bbox=np.zeros((n, 4)),
        dimensions=np.array([r[5] for r in rows], dtype=float),
        location=np.array([[r[3], 1.6, r[4]] for r in rows]),
        rotation_y=np.zeros(n),
        score=np.full(n, np.nan),
    )
    layout = scene_layout([("0000", 480)], rate=10, scene_samples=40)
    truth, _ = labels_to_truth({"0000": objects}, layout)
    return truth, layout


def _truth_as_detections(truth) -> SimDetections:
    obj, frame = np.nonzero(truth.present)
    label = [DETECTION_NAMES.index(CATEGORIES[c][1]) for c in truth.category[obj]]
    m = len(obj)
    return SimDetections(
        sample=truth.scene[obj] * truth.n_samples + frame,
        center=np.concatenate([truth.xy[obj, frame], truth.z[obj, None]], axis=1),
        size=truth.size[obj],
        yaw=truth.yaw[obj, frame],
        velocity=np.zeros((m, 2)),
        logit=np.full(m, 2.0),
        score=np.full(m, 1 / (1 + np.exp(-2.0))),
        label=np.array(label),
        attribute=np.full(m, -1),
        truth=obj,
        duplicate=np.zeros(m, bool),
    )


def test_hard_rates(synthetic_truth) -> None:
    """Misses (in runs), duplicates and clutter at the rates of the HARD table, over 3 seeds."""
    truth, layout = synthetic_truth
    clean = _truth_as_detections(truth)
    T, seeds = truth.n_samples, (0, 1, 2)
    n_samples = len(seeds) * int(layout.samples.sum())
    r50 = np.linalg.norm(clean.center[:, :2], axis=1) / 50
    runs = [perturb_detections(clean, truth, layout.samples, HARD, seed=s) for s in seeds]
    for name, p in HARD.classes.items():
        label = DETECTION_NAMES.index(name)
        sel = clean.label == label
        missed, after_miss, dups, tps, ghosts = [], [], 0, 0, []
        for hard in runs:
            mine = hard.label == label
            tp = mine & (hard.truth >= 0) & ~hard.duplicate
            kept = np.zeros(truth.present.shape, bool)
            kept[hard.truth[tp], hard.sample[tp] % T] = True
            miss = (
                truth.present
                & ~kept
                & (np.array([c[1] for c in CATEGORIES])[truth.category] == name)[:, None]
            )
            missed.append(miss[clean.truth[sel], clean.sample[sel] % T])
            after_miss.append(miss[:, 1:][miss[:, :-1] & truth.present[:, 1:]])
            dups, tps = dups + int((mine & hard.duplicate).sum()), tps + int(tp.sum())
            ghosts.append(hard.center[mine & (hard.truth < 0)])
        expected = np.mean(p.miss[0] + p.miss[1] * r50[sel])
        assert np.mean(np.concatenate(missed)) == pytest.approx(expected, abs=0.02), name
        q = max(p.miss_persistence, expected)
        assert np.mean(np.concatenate(after_miss)) == pytest.approx(q, abs=0.05), name
        assert dups / tps == pytest.approx(p.dup_rate, abs=0.02), name
        # Ghosts per sample: births Poisson, geometric lifetimes (variance of a frame count).
        ghosts = np.concatenate(ghosts)
        live = p.clutter_persistence
        sd = np.sqrt(p.clutter_per_sample * (1 + live) / (1 - live) / n_samples)
        assert len(ghosts) / n_samples == pytest.approx(p.clutter_per_sample, abs=4 * sd), name
        azimuth = np.abs(np.arctan2(ghosts[:, 1], ghosts[:, 0]))
        assert np.mean(azimuth <= CAMERA_HALF_FOV) > 1 - p.clutter_near - 0.05, name
        assert np.linalg.norm(ghosts[:, :2], axis=1).max() < 55.0, name
    assert all(np.all(np.diff(h.sample) >= 0) and np.all(h.score < 1.0) for h in runs)


@needs_kitti
@pytest.mark.kitti
def test_real_val_split_converts_and_the_devkit_loads_it(tmp_path: Path) -> None:
    seqmap = read_seqmap(KITTI / "splits" / "val.seqmap")
    summary = export_benchmark(
        KITTI / "label_02",
        KITTI / "splits" / "val.seqmap",
        tmp_path / "val",
        detections_dir=KITTI / "detections" / "pointrcnn",
        levels=("clean", "hard"),
    )
    assert summary.split == "kitti_val" and summary.samples == sum(-(-n // 5) for _, n in seqmap)
    assert summary.scenes == sum(len(scene_chunks(-(-n // 5), 40)) for _, n in seqmap)
    assert min(summary.boxes.values()) > 100 and sum(summary.boxes.values()) > 2000
    assert all(0.0 < f < 0.1 for f in summary.no_points.values() if f)
    assert all(f < 0.3 for f in summary.beyond_range.values())
    clean, hard = (summary.detections[lv][1] for lv in ("clean", "hard"))
    assert summary.samples < clean < hard
    # every ground-truth box is in the camera's view (the crop drops no labelled object)
    tables = _tables(tmp_path / "val")
    pose = {e["token"]: e for e in tables["ego_pose"]}
    sample_pose = {d["sample_token"]: pose[d["ego_pose_token"]] for d in tables["sample_data"]}
    by_sample: dict[str, list] = {}
    for a in tables["sample_annotation"]:
        by_sample.setdefault(a["sample_token"], []).append(a)
    for token, anns in by_sample.items():
        boxes = Boxes.from_arrays(
            center=[a["translation"] for a in anns],
            size=[a["size"] for a in anns],
            yaw=yaw_from_quaternion(np.array([a["rotation"] for a in anns])),
            label=[class_id("car")] * len(anns),
        )
        ego = sample_pose[token]
        visible = in_camera_view(boxes, np.array(ego["translation"]), np.array(ego["rotation"]))
        assert visible.all(), (token, [anns[i]["translation"] for i in np.flatnonzero(~visible)])
    # The official devkit on the smallest val sequence (0012: 78 frames, one scene).
    pytest.importorskip("motmetrics")
    from easypoly.eval.nuscenes.official import evaluate_official

    (tmp_path / "one.seqmap").write_text("0012 empty 000000 000078\n")
    one = export_benchmark(
        KITTI / "label_02",
        tmp_path / "one.seqmap",
        tmp_path / "one",
        detections_dir=KITTI / "detections" / "pointrcnn",
        levels=("clean",),
    )
    tracks = tmp_path / "tracks.json"
    assert _track_and_eval(one.dataroot, one.split, one.detections["clean"][0], tracks) == 0
    official = evaluate_official(one.dataroot, one.version, one.split, tracks, tmp_path / "ev")
    fast = evaluate_fast(one.dataroot, one.version, one.split, tracks)
    for key in ("amota", "amotp", "mota", "gt", "tp", "fp", "fn", "ids"):
        assert official[key] == pytest.approx(fast[key], abs=1e-6), key
    assert official["gt"] > 0


def test_world_frame_from_the_labels_and_truth_velocities(tmp_path: Path) -> None:
    """A camera driving at 10 m/s past three parked cars: with the estimated ego motion the
    cars keep their place in the tables and the ego poses advance 5 m per key frame; their
    detections get a velocity near 0 (the truth plus detector-like noise). Without ego motion
    every car drifts towards the camera at 10 m/s."""
    parked = [(-4.0, 20.0), (3.5, 35.0), (5.0, 50.0)]
    labels = [
        _label(f, k, "Car", x, z - 1.0 * f) for f in range(21) for k, (x, z) in enumerate(parked)
    ]
    dets = [_det(f, 2, 4.0, x, z - 1.0 * f) for f in range(0, 21, 5) for x, z in parked]
    paths = _write_kitti(tmp_path / "kitti", {"0000": (21, labels, dets)})
    for ego_motion, drift in (("labels", 0.0), ("none", 10.0)):
        out = tmp_path / ego_motion
        export_benchmark(
            paths["labels"],
            paths["seqmap"],
            out,
            detections_dir=paths["detections"],
            levels=("clean",),
            ego_motion=ego_motion,
        )
        tables = _tables(out)
        ego = np.array([p["translation"][:2] for p in tables["ego_pose"]])
        np.testing.assert_allclose(np.diff(ego[:, 0]), 5.0 * (drift == 0.0), atol=1e-3)
        by_instance: dict[str, list] = {}
        for ann in tables["sample_annotation"]:
            by_instance.setdefault(ann["instance_token"], []).append(ann["translation"][:2])
        for track in by_instance.values():
            steps = np.linalg.norm(np.diff(np.array(track), axis=0), axis=1)
            np.testing.assert_allclose(steps, 0.5 * drift, atol=1e-3)
        boxes = json.loads((out / "detections_clean.json").read_text())["results"]
        speed = [np.hypot(*b["velocity"]) for frame in boxes.values() for b in frame]
        assert len(speed) == 15
        assert abs(np.median(speed) - drift) < 1.0
