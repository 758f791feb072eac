"""Building blocks of the fast nuScenes evaluator against the devkit's own pieces (bit for bit
where the devkit's rounding decides), input validation, and scenarios with known answers."""

from __future__ import annotations

import dataclasses
import json
from collections import defaultdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from easypoly.errors import InputError
from easypoly.eval.nuscenes import fast_kernel as kern
from easypoly.eval.nuscenes.fast import evaluate_fast, recall_thresholds
from easypoly.eval.nuscenes.fast_boxes import BoxTable, Frames
from easypoly.eval.nuscenes.fast_data import in_bike_racks, interpolate, track_mean_scores
from easypoly.eval.nuscenes.fast_match import devkit_distances, min_cost_assignment
from easypoly.sim.perturb import PERFECT, perturbed_submission

coords = st.floats(-3000, 3000, allow_nan=False, width=64)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 12), st.integers(1, 12), st.integers(0, 2**32 - 1), st.booleans())
def test_distances_bitwise_sklearn(k, n, seed, near):
    from sklearn.metrics.pairwise import euclidean_distances

    rng = np.random.default_rng(seed)
    gt = rng.uniform(-2000, 2000, (k, 2))
    pred = gt[rng.integers(0, k, n)] + (rng.normal(0, 1, (n, 2)) if near else 0.0)
    ref = euclidean_distances(np.array([tuple(p) for p in gt]), np.array([tuple(p) for p in pred]))
    assert np.array_equal(devkit_distances(gt, pred), ref)
    # Batched by shape (the compiled path) gives the same numbers.
    off, buf = kern.combo_distances(
        gt, pred, np.array([k]), np.array([0]), np.array([n]), np.array([0]), np.arange(n)
    )
    assert np.array_equal(buf.reshape(k, n), ref)


@settings(max_examples=60, deadline=None)
@given(arrays(np.int64, st.integers(0, 60), elements=st.integers(0, 4)), st.integers(0, 2**32 - 1))
def test_track_mean_scores_bitwise_np_mean(track, seed):
    score = np.random.default_rng(seed).random(len(track))
    expected = np.array([np.mean(list(score[track == t])) for t in track])
    assert np.array_equal(track_mean_scores(track, score), expected)


def test_min_cost_assignment_as_motmetrics():
    from motmetrics.lap import linear_sum_assignment

    rng = np.random.default_rng(0)
    for _ in range(200):
        cost = rng.choice([0.5, 1.0, 1.5, 1.9], size=(rng.integers(1, 6), rng.integers(1, 6)))
        cost[rng.random(cost.shape) < 0.4] = np.nan
        rows, cols = min_cost_assignment(cost)
        ref_rows, ref_cols = linear_sum_assignment(cost, solver="scipy")
        assert np.array_equal(rows, ref_rows) and np.array_equal(cols, ref_cols)


def test_interpolation_as_devkit():
    pytest.importorskip("nuscenes")
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.tracking.data_classes import TrackingBox
    from nuscenes.eval.tracking.loaders import interpolate_tracks

    config_factory("tracking_nips_2019")  # registers the tracking names
    rng = np.random.default_rng(3)
    stamps = np.cumsum(rng.integers(400_000, 600_000, 12)) + 1_533_000_000_000_000
    names = ["car", "pedestrian", "truck"]
    rows = []  # (frame, track, x, y, class, score)
    for track in range(6):
        present = np.sort(rng.choice(12, rng.integers(1, 9), replace=False))
        score = float(rng.random())
        for f in present:
            rows.append((int(f), track, *rng.uniform(-900, 900, 2), names[rng.integers(3)], score))
    rows.sort(key=lambda r: r[0])
    by_stamp = defaultdict(list, {int(s): [] for s in stamps})
    for f, track, x, y, name, score in rows:
        by_stamp[int(stamps[f])].append(
            TrackingBox(
                translation=(x, y, 0.0),
                tracking_id=f"id{track}",
                tracking_name=name,
                tracking_score=score,
            )
        )
    ref = interpolate_tracks(by_stamp)
    frames = Frames(
        tokens=[str(i) for i in range(12)],
        scene=np.zeros(12, dtype=np.int64),
        timestamp=stamps.astype(np.int64),
        ego_xy=np.zeros((12, 2)),
    )
    table = BoxTable(
        frame=np.array([r[0] for r in rows], dtype=np.int64),
        xy=np.array([r[2:4] for r in rows], dtype=np.float64),
        label=np.array([names.index(r[4]) for r in rows], dtype=np.int64),
        track=np.array([r[1] for r in rows], dtype=np.int64),
        score=np.array([r[5] for r in rows], dtype=np.float64),
    )
    mine = interpolate(table, frames)
    expected = [
        (
            f,
            int(b.tracking_id[2:]),
            b.translation[0],
            b.translation[1],
            names.index(b.tracking_name),
            b.tracking_score,
        )
        for f, s in enumerate(stamps)
        for b in ref[int(s)]
    ]
    got = list(
        zip(
            mine.frame.tolist(),
            mine.track.tolist(),
            mine.xy[:, 0].tolist(),
            mine.xy[:, 1].tolist(),
            mine.label.tolist(),
            mine.score.tolist(),
            strict=True,
        )
    )
    assert got == expected


def test_bike_rack_test_as_devkit():
    pytest.importorskip("nuscenes")
    from nuscenes.utils.data_classes import Box
    from nuscenes.utils.geometry_utils import points_in_box
    from pyquaternion import Quaternion

    rng = np.random.default_rng(4)
    racks = []
    for k in range(6):
        q = rng.normal(size=4)
        racks.append(
            (k % 3, rng.uniform(-5, 5, 3).tolist(), rng.uniform(0.5, 4, 3).tolist(), q.tolist())
        )
    points = rng.uniform(-7, 7, (400, 3))
    frame = rng.integers(0, 3, 400)
    expected = np.zeros(400, dtype=bool)
    for f, centre, size, q in racks:
        box = Box(centre, size, Quaternion(q))
        inside = points_in_box(box, points.T)
        expected |= inside & (frame == f)
    got = in_bike_racks(points, frame, racks)
    assert expected.any() and np.array_equal(got, expected)


def test_recall_thresholds_sampling():
    thresholds, recalls = recall_thresholds(np.array([0.9, 0.5, 0.5, 0.2]), gt_count=8)
    assert recalls[0] == 1.0 and recalls[-1] == pytest.approx(0.1)
    reached = recalls <= 0.5
    assert np.isnan(thresholds[~reached]).all() and not np.isnan(thresholds[reached]).any()
    assert np.all(np.diff(thresholds[reached]) >= 0)
    assert all(np.isnan(recall_thresholds(np.zeros(0), 5)[0]))


@pytest.fixture(scope="module")
def small_world(tmp_path_factory):
    from easypoly.sim import simulate_world

    return simulate_world(tmp_path_factory.mktemp("fast_units"), scenes=2, samples=8, seed=2)


def _write(path, sub) -> str:
    path.write_text(json.dumps(sub))
    return str(path)


def test_perfect_tracks_score_perfectly(small_world, tmp_path):
    w = small_world
    visible = dataclasses.replace(PERFECT, invisible=False)
    sub = perturbed_submission(w.dataroot, w.version, w.split, perturbation=visible)
    summary = evaluate_fast(w.dataroot, w.version, w.split, _write(tmp_path / "p.json", sub))
    for metric, value in (
        ("amota", 1.0),
        ("mota", 1.0),
        ("recall", 1.0),
        ("ids", 0),
        ("fp", 0),
        ("fn", 0),
        ("frag", 0),
        ("ml", 0),
        ("lgd", 0.0),
        ("tid", 0.0),
    ):
        assert summary[metric] == value, metric
    assert summary["motp"] < 1e-4  # sklearn's rounding: coinciding boxes are ~1e-5 m apart
    # Boxes of annotations without points are false positives (their ground truth is removed).
    noisy = evaluate_fast(
        w.dataroot,
        w.version,
        w.split,
        _write(
            tmp_path / "q.json",
            perturbed_submission(w.dataroot, w.version, w.split, perturbation=PERFECT),
        ),
    )
    assert noisy["mota"] < 1.0


def test_swapping_ids_costs_switches(small_world, tmp_path):
    w = small_world
    sub = perturbed_submission(w.dataroot, w.version, w.split, perturbation=PERFECT)
    base = evaluate_fast(w.dataroot, w.version, w.split, _write(tmp_path / "a.json", sub))
    tokens = list(sub["results"])
    for token in tokens[len(tokens) // 4 :]:  # every box of the later samples gets a fresh id
        for box in sub["results"][token]:
            box["tracking_id"] = f"{box['tracking_id']}-{token[:6]}"
    worse = evaluate_fast(w.dataroot, w.version, w.split, _write(tmp_path / "b.json", sub))
    assert worse["ids"] > base["ids"] and worse["amota"] < base["amota"]


def test_empty_submission_scores_zero(small_world, tmp_path):
    w = small_world
    sub = {
        "meta": {},
        "results": {
            t: []
            for t in perturbed_submission(w.dataroot, w.version, w.split, perturbation=PERFECT)[
                "results"
            ]
        },
    }
    summary = evaluate_fast(w.dataroot, w.version, w.split, _write(tmp_path / "e.json", sub))
    assert summary["amota"] == 0.0 and summary["amotp"] == 2.0 and summary["recall"] == 0.0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r, t: r.pop(t[0]), "missing"),
        (lambda r, t: r[t[1]].append(dict(r[t[1]][0])), "appears twice"),
        (lambda r, t: r[t[1]][0].update(tracking_name="tram"), "tracking_name"),
        (lambda r, t: r[t[1]][0].update(translation=[1.0, 2.0]), "translation"),
        (lambda r, t: r[t[1]][0].update(tracking_score=float("nan")), "tracking_score"),
        (
            lambda r, t: r[t[1]].extend(dict(r[t[1]][0], tracking_id=f"x{i}") for i in range(500)),
            "at most 500",
        ),
    ],
)
def test_invalid_submissions_name_the_sample(small_world, tmp_path, edit, message):
    w = small_world
    sub = perturbed_submission(w.dataroot, w.version, w.split, perturbation=PERFECT)
    tokens = [t for t in sub["results"] if sub["results"][t]]
    edit(sub["results"], tokens)
    with pytest.raises(InputError, match=message) as error:
        evaluate_fast(w.dataroot, w.version, w.split, _write(tmp_path / "bad.json", sub))
    assert tokens[0] in str(error.value) or tokens[1] in str(error.value)


def test_compiled_numpy_and_chunked_paths_agree(small_world, tmp_path, monkeypatch):
    from easypoly import _numba
    from easypoly.eval.nuscenes import fast_match
    from easypoly.sim.perturb import Perturbation

    w = small_world
    crowded = Perturbation(jitter=1.0, swap=0.2, duplicate=0.5, false_positives=3.0)
    path = _write(tmp_path / "c.json", perturbed_submission(
        w.dataroot, w.version, w.split, seed=7, perturbation=crowded))  # fmt: skip
    reference = evaluate_fast(w.dataroot, w.version, w.split, path)
    monkeypatch.setattr(fast_match, "_DISTANCE_BUDGET", 64)  # many small chunks
    chunked = evaluate_fast(w.dataroot, w.version, w.split, path)
    monkeypatch.setitem(_numba._state, "enabled", False)
    plain = evaluate_fast(w.dataroot, w.version, w.split, path)
    for other in (chunked, plain):
        assert json.dumps(other["label_metrics"]) == json.dumps(reference["label_metrics"])
