"""Offline mode end to end: config section, run_scene hook, executors, CLI flags, KITTI, AMOTA."""

from __future__ import annotations

import pytest
import yaml
from scenes import make_scene as shared_scene

from easypoly.cli import main
from easypoly.commands.track import scene_inputs
from easypoly.config import load_config
from easypoly.datasets.kitti import read_results
from easypoly.datasets.nuscenes import load_split, read_detections, write_submission
from easypoly.errors import InputError
from easypoly.offline import postprocess
from easypoly.pipeline.executors import run_scenes
from easypoly.pipeline.scene import SceneInput, SceneResult, assign_global_ids, run_scene
from easypoly.sim import simulate_world

evaluate_fast = pytest.importorskip("easypoly.eval.nuscenes.fast").evaluate_fast

OFFLINE = {"offline.enabled": True}


def make_scene(name: str, seed: int) -> SceneInput:
    """14 frames at uneven times (0.4-0.6 s), noisier and more often missed than the pipeline
    tests' scenes."""
    return shared_scene(name, seed, 14, seen=0.8, noise=0.2, max_clutter=2, uneven=True)


def canonical(results) -> dict:
    """Every id, matched flag and box field of the merged output, bitwise."""
    return {
        token: [frame.ids.tobytes(), frame.matched.tobytes()]
        + [getattr(frame.boxes, f).tobytes() for f in ("center", "size", "yaw", "velocity",
                                                       "score", "label")]
        for token, frame in assign_global_ids(results).items()
    }  # fmt: skip


def test_config_section_defaults_and_validation():
    config = load_config("easypoly")
    assert config.offline.enabled is False  # the online path stays the default
    params = load_config("easypoly", OFFLINE).offline.params(config.classes)
    assert params.smoothing is not None and params.max_gap == 12
    assert params.prune_min_length == 2 and not params.trim_tail and params.rescore == "mean"
    assert params.rescore_frame_weight == 0.35
    assert (params.recover.head_frames, params.recover.tail_frames) == (8, 0)
    assert params.smoothing.accel_noise == {name: 2.0 for name in config.classes}
    off = load_config(
        "easypoly",
        {"offline.smoothing.enabled": False, "offline.gaps.enabled": False,
         "offline.prune.enabled": False, "offline.rescore.mode": "length"},
    ).offline.params(config.classes)  # fmt: skip
    assert (off.smoothing, off.max_gap, off.prune_min_length, off.rescore) == (None, 0, 0, "length")
    with pytest.raises(InputError, match="offline.rescore.mode"):
        load_config("easypoly", {"offline.rescore.mode": "median"})
    with pytest.raises(InputError, match="offline.smoothing.accel_noise"):
        load_config("easypoly", {"offline.smoothing.accel_noise.carr": 1.0})


def test_run_scene_applies_postprocess_after_tracking():
    scene = make_scene("s", seed=1)
    online = run_scene(load_config("easypoly"), scene)
    config = load_config("easypoly", OFFLINE)
    offline = run_scene(config, scene)
    expected = postprocess(
        online.tracks, scene.timestamps, config.offline.params(config.classes), scene.frames
    )
    want = SceneResult(online.name, online.sample_tokens, expected, online.num_ids)
    assert canonical([offline]) == canonical([want])
    assert offline.num_ids == online.num_ids
    assert canonical([offline]) != canonical([online])


def test_process_pool_output_identical_to_serial_with_offline_on():
    scenes = [make_scene(f"scene-{i}", seed=i) for i in range(4)]
    config = load_config("easypoly", OFFLINE)
    serial = run_scenes(config, scenes, engine="serial")
    pooled = run_scenes(config, scenes, engine="process", workers=2)
    assert canonical(pooled) == canonical(serial)


def test_track_command_offline_flag_equals_the_override_and_is_recorded(tmp_path):
    world = simulate_world(tmp_path / "world", scenes=2, samples=10, seed=6)
    args = [
        "track", "--dataroot", str(world.dataroot), "--version", world.version, "--split",
        world.split, "--detections", str(world.detections_path), "--workers", "1", "--quiet",
    ]  # fmt: skip
    flag, override, online = tmp_path / "flag.json", tmp_path / "set.json", tmp_path / "on.json"
    assert main([*args, "--out", str(flag), "--offline"]) == 0
    assert main([*args, "--out", str(override), "--set", "offline.enabled=true"]) == 0
    assert main([*args, "--out", str(online)]) == 0
    assert flag.read_bytes() == override.read_bytes() != online.read_bytes()
    assert yaml.safe_load((tmp_path / "flag.config.yaml").read_text())["offline"]["enabled"]
    assert not yaml.safe_load((tmp_path / "on.config.yaml").read_text())["offline"]["enabled"]


CALIB = """\
P2: 7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.72854e+02 2.163791e-01 0 0 1 0
R0_rect: 1 0 0 0 1 0 0 0 1
Tr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0
"""


def test_kitti_track_offline_fills_a_short_gap_and_composes_with_track_scores(tmp_path):
    """One car driving away, undetected in frames 10-13: online the tracker coasts 1 frame
    (kitti preset: punish_num 1, max_age 10) and leaves 11-13 out; offline fills them (gap of
    3 <= max_gap 8)."""
    (tmp_path / "det" / "Car").mkdir(parents=True)
    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "0000.txt").write_text(CALIB)
    (tmp_path / "seqmap").write_text("0000 empty 000000 000030\n")
    rows = [
        f"{f},2,500,150,600,250,{4 + 0.1 * (f % 3)},1.5,1.6,4.0,-3.0,1.6,{8 + 0.5 * f},-1.5708,0"
        for f in range(30)
        if not 10 <= f <= 13
    ]
    (tmp_path / "det" / "Car" / "0000.txt").write_text("\n".join(rows) + "\n")
    args = [
        "kitti", "track", "--detections", str(tmp_path / "det"), "--seqmap",
        str(tmp_path / "seqmap"), "--calib", str(tmp_path / "calib"), "--quiet",
    ]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "on")]) == 0
    assert main([*args, "--out", str(tmp_path / "off"), "--offline", "--scores", "track"]) == 0
    on, off = (
        read_results(tmp_path / "on" / "0000.txt"),
        read_results(tmp_path / "off" / "0000.txt"),
    )
    assert sorted(set(range(30)) - set(on.frame.tolist())) == [11, 12, 13]
    assert sorted(off.frame.tolist()) == list(range(30)) and len(set(off.track_id)) == 1
    assert len(set(off.score.tolist())) == 1  # --scores track: one exact score per track
    config = yaml.safe_load((tmp_path / "off" / "config.yaml").read_text())
    assert config["offline"]["enabled"] is True


def test_offline_beats_online_on_a_synthetic_world(tmp_path):
    """A synthetic world of 6 scenes x 40 samples (seed 40: not a tuning world of the preset),
    default offline settings: offline AMOTA above online's, with fewer misses (filled gaps,
    recovered heads). Seen: AMOTA 0.783 online, 0.816 offline; FN 405 vs 369 (seed 41: 0.659
    vs 0.763)."""
    world = simulate_world(tmp_path / "w", scenes=6, samples=40, seed=40)
    split = load_split(world.dataroot, world.version, world.split)
    scenes = scene_inputs(split, read_detections(world.detections_path, split))
    metrics = []
    for overrides in ({}, OFFLINE):
        tracks = assign_global_ids(run_scenes(load_config("easypoly", overrides), scenes))
        path = tmp_path / "tracks.json"
        write_submission(path, split, tracks)
        metrics.append(evaluate_fast(world.dataroot, world.version, world.split, path))
    online, offline = metrics
    assert offline["amota"] > online["amota"] + 0.005, (online["amota"], offline["amota"])
    assert offline["fn"] < online["fn"]
