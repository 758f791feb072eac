"""`easypoly track` and `easypoly demo` end to end on a small simulated world."""

from __future__ import annotations

import json

import pytest
import yaml

from easypoly.cli import main
from easypoly.config import load_config
from easypoly.datasets.nuscenes import load_split, read_submission
from easypoly.sim import simulate_world


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return simulate_world(tmp_path_factory.mktemp("world"), scenes=3, samples=12, seed=5)


def track(world, out, *extra: str) -> int:
    return main(
        [
            "track", "--dataroot", str(world.dataroot), "--version", world.version,
            "--split", world.split, "--detections", str(world.detections_path),
            "--out", str(out), "--quiet", *extra,
        ]
    )  # fmt: skip


def test_track_writes_submission_and_config_and_is_identical_in_parallel(world, tmp_path):
    serial, pooled = tmp_path / "serial.json", tmp_path / "pooled.json"
    assert track(world, serial, "--workers", "1") == 0
    assert track(world, pooled, "--workers", "2", "--engine", "process") == 0
    assert serial.read_bytes() == pooled.read_bytes()
    split = load_split(world.dataroot, world.version, world.split)
    submission = read_submission(serial, split)
    assert set(submission.by_sample) == set(split.sample_tokens)
    ids = {}  # every id lives in one scene only
    for scene in split.scenes:
        for token in scene.sample_tokens:
            for i in submission.by_sample[token].ids.tolist():
                assert ids.setdefault(i, scene.name) == scene.name
    config = yaml.safe_load((tmp_path / "serial.config.yaml").read_text())
    assert config == load_config("easypoly").to_dict()
    assert json.loads(serial.read_text())["meta"]["use_lidar"] is True


def test_track_with_a_yaml_config(world, tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("base: fastpoly\nassociation: {matcher: greedy}\n")
    assert track(world, tmp_path / "out.json", "--config", str(path), "--workers", "1") == 0
    written = yaml.safe_load((tmp_path / "out.config.yaml").read_text())
    assert written["association"]["matcher"] == "greedy"


def test_track_set_overrides_the_config(world, tmp_path):
    out = tmp_path / "o.json"
    assert track(world, out, "--workers", "1", "--set", "lifecycle.min_hit=2") == 0
    assert yaml.safe_load((tmp_path / "o.config.yaml").read_text())["lifecycle"]["min_hit"] == 2


def test_track_user_errors_exit_2(world, tmp_path, capsys):
    assert track(world, tmp_path / "o.json", "--config", "no-such-preset") == 2
    assert "unknown config preset" in capsys.readouterr().err
    assert track(world, tmp_path / "o.json", "--address", "ray://x:1") == 2


def test_demo_prints_the_metrics_table(tmp_path, capsys):
    assert main(["demo", "--scenes", "2", "--samples", "10", "--keep", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "AMOTA" in out and "overall" in out
    assert (tmp_path / "tracks.json").is_file() and (tmp_path / "tracks.config.yaml").is_file()
