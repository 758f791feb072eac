"""The synthetic world: determinism, devkit compatibility, world content, detector statistics."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shared_data import KITTI

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.cli import main
from easypoly.datasets.nuscenes.submission import DEFAULT_META
from easypoly.datasets.nuscenes.tables import TABLE_NAMES as TABLES
from easypoly.errors import InputError
from easypoly.sim import World, simulate_world
from easypoly.sim.detector import DETECTION_NAMES, simulate_detections
from easypoly.sim.motion import _curvature
from easypoly.sim.profiles import PROFILES, load_profile, table
from easypoly.sim.truth import ATTRIBUTES, CATEGORIES
from easypoly.sim.world import generate_truth

REPO = Path(__file__).resolve().parents[2]
TRACKING = NUSCENES_TRACKING_CLASSES


@pytest.fixture(scope="module")
def small_world(tmp_path_factory: pytest.TempPathFactory) -> World:
    return simulate_world(tmp_path_factory.mktemp("sim") / "world", scenes=2, samples=20, seed=3)


@pytest.fixture(scope="module")
def truth():
    return generate_truth(30, 40, seed=11)


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _tables(world: World) -> dict[str, list]:
    return {
        n: json.loads((world.dataroot / world.version / f"{n}.json").read_text()) for n in TABLES
    }


def test_deterministic_from_seed(tmp_path: Path) -> None:
    a = simulate_world(tmp_path / "a", scenes=1, samples=8, seed=7)
    b = simulate_world(tmp_path / "b", scenes=1, samples=8, seed=7)
    c = simulate_world(tmp_path / "c", scenes=1, samples=8, seed=8)
    assert _digest(a.dataroot) == _digest(b.dataroot)
    assert _digest(a.dataroot) != _digest(c.dataroot)


def test_layout_and_defaults(small_world: World) -> None:
    assert small_world.version == "v1.0-synth" and small_world.split == "synth_val"
    for name in TABLES:
        assert (small_world.dataroot / small_world.version / f"{name}.json").is_file()
    splits = json.loads((small_world.dataroot / small_world.version / "splits.json").read_text())
    tables = _tables(small_world)
    assert splits == {"synth_val": [s["name"] for s in tables["scene"]]}
    (map_record,) = tables["map"]
    assert (small_world.dataroot / map_record["filename"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert all(sd["is_key_frame"] and sd["filename"] for sd in tables["sample_data"])
    stamps = [s["timestamp"] for s in tables["sample"]][:20]
    assert np.allclose(np.diff(stamps), 500_000)  # 2 Hz key frames


def test_devkit_loads_world_and_detections(small_world: World) -> None:
    pytest.importorskip("nuscenes")
    from nuscenes import NuScenes
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.common.loaders import (
        add_center_dist,
        filter_eval_boxes,
        get_samples_of_custom_split,
        load_gt_of_sample_tokens,
        load_prediction_of_sample_tokens,
    )
    from nuscenes.eval.detection.data_classes import DetectionBox
    from nuscenes.eval.tracking.data_classes import TrackingBox

    cfg = config_factory("tracking_nips_2019")  # also registers the tracking names
    nusc = NuScenes(version=small_world.version, dataroot=str(small_world.dataroot), verbose=False)
    tokens = get_samples_of_custom_split(small_world.split, nusc)
    assert len(tokens) == 2 * 20
    gt = load_gt_of_sample_tokens(nusc, tokens, TrackingBox)
    assert {b.tracking_name for b in gt.all} == set(TRACKING)
    det, _ = load_prediction_of_sample_tokens(
        str(small_world.detections_path), 500, DetectionBox, tokens
    )
    assert set(det.sample_tokens) == set(tokens)
    assert {b.detection_name for b in det.all} <= set(DETECTION_NAMES)
    # The detections as a tracking submission (one id per box) pass the TrackingBox loader.
    data = json.loads(small_world.detections_path.read_text())
    tracking = {
        tok: [
            {
                **{
                    k: b[k] for k in ("sample_token", "translation", "size", "rotation", "velocity")
                },
                "tracking_id": f"{tok}-{i}",
                "tracking_name": b["detection_name"],
                "tracking_score": b["detection_score"],
            }
            for i, b in enumerate(boxes)
            if b["detection_name"] in TRACKING
        ]
        for tok, boxes in data["results"].items()
    }
    path = small_world.dataroot / "as_tracks.json"
    path.write_text(json.dumps({"meta": data["meta"], "results": tracking}))
    pred, _ = load_prediction_of_sample_tokens(str(path), 500, TrackingBox, tokens)
    assert len(pred.all) > 0
    # The devkit's filters remove boxes without points and bicycles in racks.
    n_before = len(gt.all)
    gt = filter_eval_boxes(nusc, add_center_dist(nusc, gt), cfg.class_range)
    assert 0 < len(gt.all) < n_before


def test_devkit_scores_perfect_tracks_one(small_world: World, tmp_path: Path) -> None:
    pytest.importorskip("motmetrics")
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.tracking.evaluate import TrackingEval
    from nuscenes.eval.tracking.utils import category_to_tracking_name

    tables = _tables(small_world)
    cat = {c["token"]: c["name"] for c in tables["category"]}
    inst = {i["token"]: cat[i["category_token"]] for i in tables["instance"]}
    results = {s["token"]: [] for s in tables["sample"]}
    for a in tables["sample_annotation"]:
        name = category_to_tracking_name(inst[a["instance_token"]])
        if name is None or a["num_lidar_pts"] + a["num_radar_pts"] == 0:
            continue
        results[a["sample_token"]].append(
            {
                "sample_token": a["sample_token"],
                "translation": a["translation"],
                "size": a["size"],
                "rotation": a["rotation"],
                "velocity": [0.0, 0.0],
                "tracking_id": a["instance_token"],
                "tracking_name": name,
                "tracking_score": 1.0,
            }
        )
    path = tmp_path / "perfect.json"
    path.write_text(json.dumps({"meta": DEFAULT_META, "results": results}))
    ev = TrackingEval(
        config_factory("tracking_nips_2019"),
        str(path),
        small_world.split,
        str(tmp_path / "eval"),
        small_world.version,
        str(small_world.dataroot),
        verbose=False,
    )
    summary = ev.main(render_curves=False)
    assert summary["amota"] == pytest.approx(1.0)
    assert summary["ids"] == 0


def test_detection_file_format(small_world: World) -> None:
    data = json.loads(small_world.detections_path.read_text())
    tables = _tables(small_world)
    assert set(data["results"]) == {s["token"] for s in tables["sample"]}
    assert set(data["meta"]) >= {"use_camera", "use_lidar", "use_radar", "use_map", "use_external"}
    for token, boxes in data["results"].items():
        assert len(boxes) <= 500
        for b in boxes:
            assert b["sample_token"] == token
            assert len(b["translation"]) == 3 and len(b["size"]) == 3 and len(b["velocity"]) == 2
            assert min(b["size"]) > 0 and math.isclose(
                np.linalg.norm(b["rotation"]), 1.0, abs_tol=1e-6
            )
            assert 0.0 < b["detection_score"] < 1.0 and isinstance(b["detection_score"], float)
            assert b["detection_name"] in DETECTION_NAMES
            assert b["attribute_name"] in ATTRIBUTES or b["attribute_name"] == ""
            assert all(map(math.isfinite, b["translation"] + b["size"] + b["velocity"]))


def test_tables_are_consistent(small_world: World) -> None:
    t = _tables(small_world)
    ann = {a["token"]: a for a in t["sample_annotation"]}
    samples = {s["token"]: s for s in t["sample"]}
    for inst in t["instance"]:
        chain, tok = [], inst["first_annotation_token"]
        while tok:
            chain.append(ann[tok])
            tok = ann[tok]["next"]
        assert (
            len(chain) == inst["nbr_annotations"]
            and chain[-1]["token"] == inst["last_annotation_token"]
        )
        stamps = [samples[a["sample_token"]]["timestamp"] for a in chain]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    for a in t["sample_annotation"]:
        assert a["visibility_token"] in {"1", "2", "3", "4"} and len(a["attribute_tokens"]) <= 1
    names = {c["name"] for c in t["category"]}
    assert {"static_object.bicycle_rack", "movable_object.barrier"} <= names


def test_world_content(truth) -> None:
    w = truth
    names = np.array([c[0] for c in CATEGORIES])[w.category]
    det_names = {c[1] for c in CATEGORIES if c[1]}
    present_names = {CATEGORIES[c][1] for c in np.unique(w.category[w.present.any(axis=1)])}
    assert det_names <= present_names | {None}
    assert (names == "static_object.bicycle_rack").any() and w.rack.any()
    # The ego drives, sometimes stops.
    ego_speed = np.linalg.norm(np.diff(w.ego_xy, axis=1), axis=2) / 0.5
    assert 3.0 < ego_speed.mean() < 15.0 and (ego_speed < 0.2).any()
    # Objects enter and leave annotation range; occlusion gaps inside tracks have no points.
    first = w.present.argmax(axis=1)
    last = w.n_samples - 1 - w.present[:, ::-1].argmax(axis=1)
    seen = w.present.any(axis=1)
    assert (first[seen] > 0).sum() > 100 and (last[seen] < w.n_samples - 1).sum() > 100
    no_pts = w.present & (w.lidar_pts + w.radar_pts == 0)
    near = w.range_to_ego() < 20.0
    assert (w.occlusion[no_pts & near] == 3).mean() > 0.8  # near: occlusion; far: sparse points
    assert no_pts[~near & w.present].mean() > no_pts[near & w.present].mean()
    inside = (np.arange(w.n_samples)[None] > first[:, None]) & (
        np.arange(w.n_samples)[None] < last[:, None]
    )
    assert (no_pts & inside & (w.occlusion == 3)).any()
    # Parked vehicles do not move; moving vehicles head where they go (small slip angle).
    speed = np.linalg.norm(w.velocity, axis=2)
    parked = w.attribute == ATTRIBUTES.index("vehicle.parked")
    assert parked.any() and np.all(speed[parked] == 0)
    moving = w.attribute == ATTRIBUTES.index("vehicle.moving")
    heading = np.arctan2(w.velocity[..., 1], w.velocity[..., 0])
    slip = np.abs((heading - w.yaw + np.pi) % (2 * np.pi) - np.pi)[moving & (speed > 1.0)]
    assert np.quantile(slip, 0.99) < 0.25
    assert speed[moving].max() < 25.0
    # Vehicles turn: yaw changes by about 90 degrees over a scene for some.
    vehicle = np.isin(names, ["vehicle.car", "vehicle.truck", "vehicle.bus.rigid"])
    turn = np.abs((w.yaw[:, -1] - w.yaw[:, 0] + np.pi) % (2 * np.pi) - np.pi)
    assert ((turn > 1.2) & vehicle).sum() > 10
    # Car following: vehicles heading the same way almost never overlap.
    overlaps, frames = 0, 0
    for sc in range(w.n_scenes):
        idx = np.flatnonzero((w.scene == sc) & vehicle & w.present.any(axis=1))
        for t in range(0, w.n_samples, 4):
            d = np.linalg.norm(w.xy[idx, t][:, None] - w.xy[idx, t][None], axis=2)
            dyaw = np.abs(
                (w.yaw[idx, t][:, None] - w.yaw[idx, t][None] + np.pi) % (2 * np.pi) - np.pi
            )
            overlaps += np.triu((d < 1.0) & (dyaw < 0.3), 1).sum()
            frames += len(idx)
    assert overlaps <= 1e-3 * frames
    # Pedestrians move and stand.
    ped = w.attribute == ATTRIBUTES.index("pedestrian.moving")
    assert ped.any() and (w.attribute == ATTRIBUTES.index("pedestrian.standing")).any()
    assert 0.5 < speed[ped].mean() < 2.0


@settings(max_examples=50, deadline=None)
@given(
    radius=st.floats(5.0, 30.0),
    phi=st.sampled_from([-np.pi / 2, np.pi / 2, np.pi / 3]),
    s_turn=st.floats(0.0, 50.0),
)
def test_curvature_profile_turns_by_phi(radius: float, phi: float, s_turn: float) -> None:
    s = np.linspace(-10.0, s_turn + radius * abs(phi) + 10.0, 20001)
    k = _curvature(s, np.full_like(s, s_turn), np.full_like(s, phi), np.full_like(s, radius))
    assert np.sum(0.5 * (k[1:] + k[:-1]) * np.diff(s)) == pytest.approx(phi, rel=2e-3)
    assert np.max(np.abs(k)) < 2.0 / radius


@pytest.mark.parametrize("profile_name", PROFILES)
def test_detector_statistics_match_profile(truth, profile_name: str) -> None:
    w = truth
    profile = load_profile(profile_name)
    d = simulate_detections(w, profile, seed=5)
    T = w.n_samples
    r = w.range_to_ego()
    tp = (d.truth >= 0) & ~d.duplicate
    obj, frame = d.truth[tp], d.sample[tp] % T
    hit = np.zeros(w.present.shape, dtype=bool)
    hit[obj, frame] = True
    det_name = np.array([c[1] or "" for c in CATEGORIES])[w.category]
    for name in ("car", "pedestrian"):
        p = profile.params(name)
        eligible = w.present & (w.lidar_pts > 0) & (w.occlusion == 0) & (det_name == name)[:, None]
        for lo, hi in ((5.0, 20.0), (20.0, 40.0)):
            m = eligible & (r >= lo) & (r < hi)
            expected = table(p["recall"], r[m]).mean()
            assert hit[m].mean() == pytest.approx(expected, abs=0.08), (name, lo)
        # Position errors along / across the heading, normalised by the profile's sigma.
        sel = det_name[obj] == name
        o, f = obj[sel], frame[sel]
        delta = d.center[tp][sel, :2] - w.xy[o, f]
        c, s = np.cos(w.yaw[o, f]), np.sin(w.yaw[o, f])
        along = (delta[:, 0] * c + delta[:, 1] * s) / table(p["pos_sigma_long"], r[o, f])
        across = (-delta[:, 0] * s + delta[:, 1] * c) / table(p["pos_sigma_lat"], r[o, f])
        # The tables are robust sigmas (1.4826 MAD), also of the score-scaled mixture.
        mad = lambda x: 1.4826 * np.median(np.abs(x - np.median(x)))  # noqa: E731
        assert mad(along) == pytest.approx(1.0, abs=0.1)
        assert mad(across) == pytest.approx(1.0, abs=0.1)
        # Better-scored boxes are better localised: slope of log|error| on the score's
        # standardised logit residual is about the profile's (car: -0.27).
        a, b, sd = p["tp_logit"]
        logit = np.log(d.score[tp][sel] / (1 - d.score[tp][sel]))
        z = (logit - a - b * r[o, f]) / sd
        u = np.concatenate([along, across])
        ok = (np.abs(u) > 1e-6) & np.isfinite(np.concatenate([z, z]))
        slope = np.polyfit(np.concatenate([z, z])[ok], np.log(np.abs(u[ok])), 1)[0]
        assert slope == pytest.approx(p["score_error_slope"]["position"], abs=0.06), name
        dyaw = np.abs((d.yaw[tp][sel] - w.yaw[o, f] + np.pi) % (2 * np.pi) - np.pi)
        assert np.mean(dyaw > np.pi / 2) == pytest.approx(p["yaw_flip_rate"], abs=0.02)
        # Misses persist: P(miss | miss) is well above the miss rate when the profile says so.
        # (the chain's P(miss | miss) is max(miss_persistence, miss rate at the current range)).
        after_miss = eligible[:, 1:] & eligible[:, :-1] & ~hit[:, :-1]
        expected = np.maximum(p["miss_persistence"], 1 - table(p["recall"], r[:, 1:][after_miss]))
        assert (~hit[:, 1:])[after_miss].mean() == pytest.approx(expected.mean(), abs=0.06)
    # True positives score higher than clutter.
    assert np.median(d.score[tp]) > np.median(d.score[d.truth < 0]) + 0.1
    # Clutter rate per frame (before the output threshold and cap) is about the profile's.
    n_frames = w.n_scenes * T
    for name in ("car", "pedestrian"):
        p = profile.params(name)
        fp = ((d.truth < 0) & (d.label == DETECTION_NAMES.index(name))).sum() / n_frames
        assert fp <= p["fp_per_frame"] * 1.15 + 0.05
        assert fp >= p["fp_per_frame"] * 0.5


def test_centerpoint_is_harsher_than_kitti(truth) -> None:
    stats = {}
    for name in PROFILES:
        d = simulate_detections(truth, load_profile(name), seed=1)
        tp = (d.truth >= 0) & ~d.duplicate
        o, f = d.truth[tp], d.sample[tp] % truth.n_samples
        err = np.linalg.norm(d.center[tp, :2] - truth.xy[o, f], axis=1)
        stats[name] = (tp.sum(), np.mean(err), (d.truth < 0).sum(), d.duplicate.sum())
    cp, kt = stats["centerpoint"], stats["kitti"]
    assert cp[0] < kt[0] and cp[1] > 1.6 * kt[1] and cp[2] > kt[2] and cp[3] > kt[3]
    assert 0.18 < cp[1] < 0.4  # mean centre error of the order of 0.3 m


def test_rack_bicycles_lie_inside_their_rack(truth) -> None:
    w = truth
    rack = w.category == [c[0] for c in CATEGORIES].index("static_object.bicycle_rack")
    bikes = np.flatnonzero(w.rack)
    racks = np.flatnonzero(rack)
    for b in bikes[:50]:
        same = racks[w.scene[racks] == w.scene[b]]
        rel = w.xy[same, 0] - w.xy[b, 0]
        c, s = np.cos(w.yaw[same, 0]), np.sin(w.yaw[same, 0])
        along = np.abs(rel[:, 0] * c + rel[:, 1] * s)
        across = np.abs(-rel[:, 0] * s + rel[:, 1] * c)
        assert np.any((along < w.size[same, 1] / 2) & (across < w.size[same, 0] / 2))


def test_simulate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    assert (
        main(
            [
                "simulate",
                "--out",
                str(out),
                "--scenes",
                "1",
                "--samples",
                "4",
                "--detector",
                "kitti",
                "--density",
                "0.5",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert str(out / "detections.json") in printed and "v1.0-synth" in printed
    assert (out / "v1.0-synth" / "sample.json").is_file()
    assert main(["simulate", "--out", str(out), "--scenes", "0"]) == 2


@pytest.mark.parametrize(
    "kwargs",
    [
        {"scenes": 0},
        {"samples": 1},
        {"density": 0.0},
        {"detector": "nope"},
        {"version": ""},
        {"split": "val"},
    ],
)
def test_bad_arguments_raise_input_error(tmp_path: Path, kwargs: dict) -> None:
    with pytest.raises(InputError):
        simulate_world(tmp_path / "x", **{"scenes": 1, "samples": 4, **kwargs})


def test_profiles_are_complete() -> None:
    for name in PROFILES:
        profile = load_profile(name)
        for det in DETECTION_NAMES:
            params = profile.params(det)
            assert 0.0 <= min(params["recall"]["value"]) <= max(params["recall"]["value"]) <= 1.0
    kitti = json.loads((REPO / "src/easypoly/sim/detector_kitti.json").read_text())
    assert kitti["source"]["frames"] > 1000 and "measured" in kitti["classes"]["car"]


def test_calibration_script_reproduces_the_kitti_profile(tmp_path: Path) -> None:
    if not (KITTI / "label_02").is_dir():
        pytest.skip(f"KITTI data not found at {KITTI}")
    out = tmp_path / "profile.json"
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "scripts" / "calibrate_detector.py"),
            "--kitti",
            str(KITTI),
            "--split",
            "train",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "wrote" in proc.stdout
    profile = json.loads(out.read_text())
    committed = json.loads((REPO / "src/easypoly/sim/detector_kitti.json").read_text())
    assert profile == committed
    car = profile["classes"]["car"]
    assert 0.8 < car["measured"]["recall_all"] < 1.0
    assert car["measured"]["centre_error_median_m"] < 0.2
    assert 0.0 <= car["yaw_flip_rate"] < 0.2
    assert car["measured"]["tp_prob_median"] > car["measured"]["fp_prob_median"]
