"""The official devkit evaluation through ``easypoly eval --official``, and the metrics report."""

from __future__ import annotations

import importlib.util
import json
import math
import sys

import numpy as np
import pytest

from easypoly.cli import main
from easypoly.datasets.nuscenes import load_split, submission_from_ground_truth, write_submission
from easypoly.errors import InputError, MissingExtraError
from easypoly.eval.nuscenes.official import evaluate_official
from easypoly.eval.nuscenes.report import format_metrics_table, write_metrics_summary
from easypoly.sim import simulate_world
from easypoly.tracks import TrackBoxes

needs_devkit = pytest.mark.skipif(
    importlib.util.find_spec("nuscenes") is None, reason="needs the 'nuscenes' extra"
)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    # 3 scenes x 10 samples: the devkit is slow.
    w = simulate_world(tmp_path_factory.mktemp("world") / "world", scenes=3, samples=10, seed=0)
    split = load_split(w.dataroot, w.version, w.split)
    perfect = submission_from_ground_truth(w.dataroot, w.version, split)
    return w, split, perfect


def _evaluate(world, tracks, tmp_path):
    w, split, _ = world
    path = write_submission(tmp_path / "tracks.json", split, tracks)
    return evaluate_official(w.dataroot, w.version, w.split, path, tmp_path / "devkit")


@needs_devkit
def test_perfect_submission_scores_one(world, tmp_path, capsys):
    w, split, perfect = world
    results = write_submission(tmp_path / "perfect.json", split, perfect)
    metrics = tmp_path / "metrics.json"
    argv = [
        "eval",
        "--dataroot",
        str(w.dataroot),
        "--version",
        w.version,
        "--split",
        w.split,
        "--results",
        str(results),
        "--out-metrics",
        str(metrics),
        "--official",
    ]
    assert main(argv) == 0
    summary = json.loads(metrics.read_text())
    assert summary["amota"] == pytest.approx(1.0)
    assert summary["mota"] == pytest.approx(1.0)
    assert summary["recall"] == pytest.approx(1.0)
    assert (summary["ids"], summary["fp"], summary["fn"], summary["frag"]) == (0, 0, 0, 0)
    out = capsys.readouterr().out
    assert "AMOTA" in out and "overall" in out and "official" in out


@needs_devkit
def test_dropped_tracks_score_lower(world, tmp_path):
    _, _, perfect = world
    dropped = {token: t.take(t.ids % 3 != 0) for token, t in perfect.items()}
    summary = _evaluate(world, dropped, tmp_path)
    assert summary["amota"] < 1.0 and summary["recall"] < 1.0
    assert summary["fn"] > 0 and summary["fp"] == 0 and summary["ids"] == 0


@needs_devkit
def test_id_switches_score_lower(world, tmp_path):
    _, split, perfect = world
    switched = {}
    for token, t in perfect.items():
        scene, frame = split.sample_index[token]
        late = frame >= len(split.scenes[scene]) // 2
        switched[token] = TrackBoxes(t.boxes, t.ids + 100_000 * late)
    summary = _evaluate(world, switched, tmp_path)
    assert summary["ids"] > 0 and summary["fp"] == 0
    assert summary["amota"] < 1.0 and summary["mota"] < 1.0


@needs_devkit
def test_invalid_submission_is_reported_before_the_devkit(world, tmp_path):
    w, split, perfect = world
    path = write_submission(tmp_path / "t.json", split, perfect)
    data = json.loads(path.read_text())
    missing = split.sample_tokens[4]
    del data["results"][missing]
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match=f"sample {missing} of split"):
        evaluate_official(w.dataroot, w.version, w.split, path, tmp_path / "devkit")


@needs_devkit
def test_split_settings_the_devkit_would_mishandle(world, tmp_path):
    w, split, perfect = world
    path = write_submission(tmp_path / "t.json", split, perfect)
    with pytest.raises(InputError, match="version ending in 'mini'"):
        evaluate_official(w.dataroot, w.version, "mini_val", path, tmp_path / "devkit")
    splits_file = w.dataroot / w.version / "splits.json"
    original = splits_file.read_text()
    try:
        splits_file.write_text(json.dumps({**json.loads(original), "val": []}))
        with pytest.raises(InputError, match="give the custom split another name"):
            evaluate_official(w.dataroot, w.version, "val", path, tmp_path / "devkit")
    finally:
        splits_file.write_text(original)


def test_missing_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "nuscenes.eval.tracking.evaluate", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'easypoly\[nuscenes\]'"):
        evaluate_official(tmp_path, "v", "s", tmp_path / "r.json", tmp_path / "o")
    argv = [
        "eval",
        "--dataroot",
        str(tmp_path),
        "--version",
        "v",
        "--split",
        "s",
        "--results",
        str(tmp_path / "r.json"),
        "--official",
    ]
    assert main(argv) == 2
    assert "easypoly[nuscenes]" in capsys.readouterr().err


SUMMARY = {
    "label_metrics": {
        key: {"car": value, "bus": math.nan}
        for key, value in [
            ("amota", 0.61234),
            ("amotp", 0.9),
            ("mota", 0.5),
            ("motp", 0.3),
            ("recall", 0.7),
            ("ids", 12.0),
            ("frag", 3.0),
            ("fp", 40.0),
            ("fn", 55.0),
        ]
    },
    "amota": 0.61234,
    "amotp": 0.9,
    "mota": 0.5,
    "motp": 0.3,
    "recall": 0.7,
    "ids": 12.0,
    "frag": 3.0,
    "fp": 40.0,
    "fn": 55.0,
    "eval_time": 1.0,
}


def test_format_metrics_table():
    lines = format_metrics_table(SUMMARY).splitlines()
    assert lines[0].split() == [
        "class",
        "AMOTA",
        "AMOTP",
        "MOTA",
        "MOTP",
        "Recall",
        "IDS",
        "FRAG",
        "FP",
        "FN",
    ]
    rows = {line.split()[0]: line.split()[1:] for line in lines if not line.startswith("-")}
    assert rows["car"] == ["0.612", "0.900", "0.500", "0.300", "0.700", "12", "3", "40", "55"]
    assert rows["bus"] == ["-"] * 9
    assert rows["overall"][0] == "0.612" and rows["overall"][5:] == ["12", "3", "40", "55"]
    assert len({len(line) for line in lines}) == 1  # fixed width


def test_write_metrics_summary_keeps_nan(tmp_path):
    path = write_metrics_summary(SUMMARY, tmp_path / "m" / "metrics_summary.json")
    back = json.loads(path.read_text())
    assert math.isnan(back["label_metrics"]["amota"]["bus"]) and back["ids"] == 12.0
    assert np.isclose(back["amota"], 0.61234)


@needs_devkit
def test_ground_truth_without_points_counts_as_false_positives(world, tmp_path):
    """Why ``visible_only`` is the default: the devkit drops zero-point ground truth."""
    w, split, perfect = world
    every = submission_from_ground_truth(w.dataroot, w.version, split, visible_only=False)
    extra = sum(map(len, every.values())) - sum(map(len, perfect.values()))
    assert extra > 0, "the simulated world should have occluded (zero-point) annotations"
    summary = _evaluate(world, every, tmp_path)
    assert summary["fp"] > 0 and summary["mota"] < 1.0
