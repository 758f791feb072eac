"""nuScenes inputs that used to give silently wrong results (issue 11): detection scores
outside [0, 1], sample tokens repeated as JSON keys, split samples missing from the detections,
more than 500 tracked boxes in a sample, result samples outside the evaluated split."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from easypoly.boxes import Boxes
from easypoly.cli import main
from easypoly.datasets.nuscenes import (
    load_split,
    read_detections,
    read_submission,
    submission_from_ground_truth,
    write_submission,
)
from easypoly.errors import InputError, InputWarning
from easypoly.eval.nuscenes.fast import evaluate_fast
from easypoly.sim import simulate_world
from easypoly.tracks import TrackBoxes


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    w = simulate_world(tmp_path_factory.mktemp("checks") / "world", scenes=2, samples=6, seed=3)
    split = load_split(w.dataroot, w.version, w.split)
    return w, split


def _detections(world) -> dict:
    return json.loads(world[0].detections_path.read_text())


def _write(path, obj) -> str:
    path.write_text(json.dumps(obj))
    return str(path)


def _with_repeated_key(data: dict, token: str, copy: list) -> str:
    """JSON text of ``data`` whose results name ``token`` a second time, last, with ``copy``."""
    text = json.dumps(data)
    assert text.endswith("}}")
    return text[:-2] + f', "{token}": {json.dumps(copy)}' + "}}"


def _track(world, tmp_path, detections, *extra):
    w, _ = world
    out = tmp_path / "tracks.json"
    argv = [
        "track",
        "--dataroot",
        str(w.dataroot),
        "--version",
        w.version,
        "--split",
        w.split,
        "--detections",
        str(detections),
        "--out",
        str(out),
        "--workers",
        "1",
        "--quiet",
        *extra,
    ]
    return main(argv), out


# --------------------------------------------------------------------------- scores


@pytest.mark.parametrize("score", [1.7, -0.2])
def test_scores_outside_unit_interval_are_errors(world, tmp_path, score):
    _, split = world
    data = _detections(world)
    token = split.sample_tokens[3]
    data["results"][token][2]["detection_score"] = score
    path = _write(tmp_path / "d.json", data)
    with pytest.raises(InputError, match=rf"sample {token} record 2: detection_score .*\[0, 1\]"):
        read_detections(path, split)
    # logits are fine for a config that maps them through the sigmoid
    dets = read_detections(path, split, logit_scores=True)
    assert score in np.concatenate([b.score for b in dets.by_sample.values()])


def test_track_command_accepts_logits_only_with_the_sigmoid(world, tmp_path, capsys):
    data = _detections(world)
    for records in data["results"].values():
        for r in records:  # probabilities -> logits
            p = min(max(r["detection_score"], 1e-6), 1 - 1e-6)
            r["detection_score"] = float(np.log(p / (1 - p)))
    path = _write(tmp_path / "logits.json", data)
    assert _track(world, tmp_path, path)[0] == 2
    assert "score_transform: sigmoid" in capsys.readouterr().err
    assert _track(world, tmp_path, path, "--set", "preprocess.score_transform=sigmoid")[0] == 0


# --------------------------------------------------------------------------- repeated keys


def test_repeated_sample_key_is_an_error_in_every_reader(world, tmp_path):
    w, split = world
    data = _detections(world)
    token = split.sample_tokens[2]
    path = tmp_path / "dup.json"
    path.write_text(_with_repeated_key(data, token, []))  # the last (empty) copy would win
    n = len(data["results"][token])
    with pytest.raises(InputError, match=rf"sample {token} appears 2 times .*\({n} \+ 0 boxes\)"):
        read_detections(path, split)
    results = json.loads(write_submission(
        tmp_path / "t.json", split, submission_from_ground_truth(w.dataroot, w.version, split)
    ).read_text())  # fmt: skip
    token = next(t for t in split.sample_tokens if results["results"][t])
    path.write_text(_with_repeated_key(results, token, []))
    with pytest.raises(InputError, match=rf"sample {token} appears 2 times"):
        read_submission(path, split)
    with pytest.raises(InputError, match=rf"sample {token} appears 2 times"):
        evaluate_fast(w.dataroot, w.version, w.split, path)


def test_repeated_key_inside_a_record_and_harmless_mentions(world, tmp_path):
    _, split = world
    data = _detections(world)
    token = split.sample_tokens[1]
    text = json.dumps(data).replace(
        f'"sample_token": "{token}"', f'"sample_token": "{token}", "sample_token": "{token}"', 1
    )
    path = tmp_path / "d.json"
    path.write_text(text)
    with pytest.raises(InputError, match="has the key 'sample_token' 2 times"):
        read_detections(path, split)
    # the key's name elsewhere (here in meta) costs a second look, not an error
    data["meta"]["note"] = 'every record has a "sample_token"'
    assert read_detections(_write(path, data), split).missing == ()


# --------------------------------------------------------------------------- missing samples


def test_missing_split_samples_are_counted_and_printed(world, tmp_path, capsys):
    _, split = world
    data = _detections(world)
    gone = split.sample_tokens[4:6]
    for token in gone:
        del data["results"][token]
    path = _write(tmp_path / "d.json", data)
    with pytest.warns(InputWarning, match=rf"2 of the 12 samples .* \(first: {gone[0]}\)"):
        dets = read_detections(path, split)
    assert dets.missing == tuple(gone) and all(len(dets.by_sample[t]) == 0 for t in gone)
    code, _ = _track(world, tmp_path, path)
    err = capsys.readouterr().err
    assert code == 0 and "easypoly track: warning: " in err and "2 of the 12 samples" in err
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_detections(world[0].detections_path, split).missing == ()


# --------------------------------------------------------------------------- 500 boxes


def test_capping_at_500_tracked_boxes_is_counted(world, tmp_path):
    _, split = world
    n = 520
    rng = np.random.default_rng(0)
    boxes = Boxes.from_arrays(
        center=rng.uniform(-20, 20, (n, 3)),
        size=np.ones((n, 3)),
        yaw=np.zeros(n),
        score=rng.uniform(0.1, 0.9, n),
        label=np.full(n, 2),  # car
    )
    tracks = {split.sample_tokens[0]: TrackBoxes(boxes, np.arange(n))}
    with pytest.warns(InputWarning, match=r"1 samples have more than 500 .* 20 boxes left out"):
        path = write_submission(tmp_path / "t.json", split, tracks)
    assert len(read_submission(path, split).by_sample[split.sample_tokens[0]]) == 500


# --------------------------------------------------------------------------- foreign samples


def test_results_outside_a_custom_split_are_ignored_as_the_devkit_does_with_a_count(
    world, tmp_path
):
    w, split = world
    data = json.loads(write_submission(
        tmp_path / "t.json", split, submission_from_ground_truth(w.dataroot, w.version, split)
    ).read_text())  # fmt: skip
    base = evaluate_fast(w.dataroot, w.version, w.split, tmp_path / "t.json")
    data["results"]["f" * 32] = data["results"][split.sample_tokens[0]]
    path = _write(tmp_path / "foreign.json", data)
    with pytest.warns(InputWarning, match=r"1 result samples are not in the evaluated"):
        summary = evaluate_fast(w.dataroot, w.version, w.split, path)
    assert summary["amota"] == base["amota"]
    # the pre-check of --official agrees with the devkit too (it ignores them on custom splits)
    with pytest.warns(InputWarning, match="1 result samples are not in split"):
        read_submission(path, split, ignore_other_samples=True)
    with pytest.raises(InputError, match="is not in split"):
        read_submission(path, split)
