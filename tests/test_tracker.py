"""Scenario tests of the Tracker: expected ids in small hand-made scenes."""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID
from easypoly.config import load_config
from easypoly.errors import InputError
from easypoly.tracker import STAGES, Tracker

CAR_SIZE = (1.95, 4.6, 1.7)


def frame(objects: list[tuple], score: float = 0.9) -> Boxes:
    """Boxes from ``(x, y, yaw, vx, vy, class name)`` tuples."""
    if not objects:
        return Boxes.empty()
    x, y, yaw, vx, vy, names = zip(*objects, strict=True)
    n = len(x)
    size = {"car": CAR_SIZE, "truck": (2.5, 6.9, 2.8), "pedestrian": (0.7, 0.7, 1.8)}
    return Boxes.from_arrays(
        center=np.c_[x, y, np.ones(n)],
        size=np.array([size[c] for c in names]),
        yaw=np.array(yaw),
        velocity=np.c_[vx, vy],
        score=np.full(n, score),
        label=np.array([CLASS_ID[c] for c in names]),
    )


def track_id_near(out, x: float, y: float, tol: float = 1.5) -> int | None:
    """Id of the output box within ``tol`` m of (x, y), or None."""
    if len(out) == 0:
        return None
    d = np.hypot(out.boxes.center[:, 0] - x, out.boxes.center[:, 1] - y)
    i = int(np.argmin(d))
    return int(out.ids[i]) if d[i] < tol else None


@pytest.fixture(params=["easypoly", "fastpoly"])
def config(request):
    return load_config(request.param)


def test_single_object_keeps_one_id(config):
    tracker = Tracker(config)
    ids = set()
    for k in range(20):
        t = 0.5 * k
        out = tracker.step(t, frame([(10.0 * t, 0.0, 0.0, 10.0, 0.0, "car")]))
        assert len(out) == 1
        ids.add(int(out.ids[0]))
    assert ids == {0}
    np.testing.assert_allclose(out.boxes.center[0, :2], [95.0, 0.0], atol=0.5)
    # velocity output is the real (vx, vy), not (speed, acceleration)
    np.testing.assert_allclose(out.boxes.velocity[0], [10.0, 0.0], atol=0.5)
    assert set(STAGES) == set(tracker.stage_seconds)


def test_crossing_objects_keep_their_ids(config):
    tracker = Tracker(config)
    seen_a, seen_b = set(), set()  # two cars crossing at right angles at the origin at t = 5 s
    for k in range(21):
        t = 0.5 * k
        a = (-25.0 + 5.0 * t, 0.0, 0.0, 5.0, 0.0, "car")
        b = (0.0, -25.0 + 5.0 * t, np.pi / 2, 0.0, 5.0, "car")
        out = tracker.step(t, frame([a, b]))
        if abs(t - 5.0) > 1.0:  # boxes overlap near the crossing; ids are checked away from it
            seen_a.add(track_id_near(out, a[0], a[1]))
            seen_b.add(track_id_near(out, b[0], b[1]))
    assert len(seen_a) == 1 and len(seen_b) == 1
    assert seen_a.isdisjoint(seen_b) and None not in seen_a | seen_b


def test_occlusion_shorter_than_max_age_keeps_the_id(config):
    tracker = Tracker(config)
    max_age = config.lifecycle.max_age.get("car")
    gap = range(10, 10 + max_age - 1)
    ids = []
    for k in range(10 + max_age + 5):
        t = 0.5 * k
        objects = [] if k in gap else [(4.0 * t, 2.0, 0.0, 4.0, 0.0, "car")]
        out = tracker.step(t, frame(objects))
        if k not in gap:
            ids.append(int(out.ids[0]))
    assert set(ids) == {0}


def test_occlusion_longer_than_max_age_starts_a_new_track(config):
    tracker = Tracker(config)
    max_age = config.lifecycle.max_age.get("car")
    for k in range(5):
        tracker.step(0.5 * k, frame([(0.0, 0.0, 0.0, 0.0, 0.0, "car")]))
    for k in range(5, 5 + max_age):
        tracker.step(0.5 * k, Boxes.empty())
    assert tracker.num_tracks == 0
    out = tracker.step(0.5 * (5 + max_age), frame([(0.0, 0.0, 0.0, 0.0, 0.0, "car")]))
    assert out.ids.tolist() == [1]


def test_unmatched_tracks_are_output_for_punish_num_frames():
    config = load_config("easypoly", {"lifecycle.punish_num": 2})
    tracker = Tracker(config)
    tracker.step(0.0, frame([(0.0, 0.0, 0.0, 0.0, 0.0, "car")]))
    counts = [len(tracker.step(0.5 * k, Boxes.empty())) for k in range(1, 5)]
    assert counts == [1, 1, 0, 0]


def test_low_score_stage_continues_tracks_but_never_starts_one():
    """With association.low_score, a detection under the score filter (0.05 < car's 0.16) keeps
    an existing car track matched; alone, it starts nothing. Without the stage the track
    misses that frame."""
    car = (0.0, 0.0, 0.0, 0.0, 0.0, "car")
    for enabled in (True, False):
        config = load_config("fastpoly", {"association.low_score.enabled": enabled})
        tracker = Tracker(config)
        tracker.step(0.0, frame([car]))
        out = tracker.step(0.5, frame([car], score=0.05))
        assert out.matched.tolist() == ([True] if enabled else [False])
        assert tracker.num_ids_issued == 1
        lone = Tracker(config)
        assert len(lone.step(0.0, frame([car], score=0.05))) == 0 and lone.num_tracks == 0


def test_hit_count_factor_scales_the_output_score():
    """lifecycle.hits_tau: output score = track score x (1 - exp(-hits / tau))."""
    tau = 1.3
    config = load_config(
        "fastpoly", {"lifecycle.hits_tau": tau, "lifecycle.score_update": "detection"}
    )
    tracker = Tracker(config)
    car = (0.0, 0.0, 0.0, 0.0, 0.0, "car")
    scores = [
        float(tracker.step(0.5 * k, frame([car], score=0.8)).boxes.score[0]) for k in range(3)
    ]
    np.testing.assert_allclose(scores, [0.8 * (1 - np.exp(-h / tau)) for h in (1, 2, 3)])


def test_hit_count_factor_per_class():
    """A per-class lifecycle.hits_tau scales the output score of its class only."""
    config = load_config(
        "fastpoly",
        {"lifecycle.hits_tau": {"default": 0.0, "car": 1.0}, "lifecycle.score_update": "detection"},
    )
    tracker = Tracker(config)
    boxes = tracker.step(0.0, frame([(0, 0, 0, 0, 0, "car"), (20, 0, 0, 0, 0, "pedestrian")]))
    by_label = dict(zip(boxes.boxes.label.tolist(), boxes.boxes.score.tolist(), strict=True))
    car, ped = CLASS_ID["car"], CLASS_ID["pedestrian"]
    np.testing.assert_allclose([by_label[car], by_label[ped]], [0.9 * (1 - np.exp(-1.0)), 0.9])


def test_output_mean_weight_blends_the_running_average_into_the_output_score():
    """lifecycle.output_mean_weight w: output score = (1 - w) x score + w x its online mean."""
    config = load_config(
        "fastpoly", {"lifecycle.output_mean_weight": 0.25, "lifecycle.score_update": "detection"}
    )
    tracker = Tracker(config)
    car = (0.0, 0.0, 0.0, 0.0, 0.0, "car")
    dets = [0.8, 0.4, 0.6]
    scores = [
        float(tracker.step(0.5 * k, frame([car], score=s)).boxes.score[0])
        for k, s in enumerate(dets)
    ]
    means = np.cumsum(dets) / np.arange(1, 4)
    np.testing.assert_allclose(scores, 0.75 * np.array(dets) + 0.25 * means)


def test_coasting_tracks_drop_acceleration_and_turn():
    """With motion.coast, a turning, accelerating car missed in the last frame is predicted at
    constant velocity (its CTRA acceleration and yaw rate zeroed); without, it keeps both."""
    start = [
        (10.0 * k * 0.5 + 0.5 * k * k, 0.2 * k, 0.1 * k, 10.0 + k, 0.0, "car") for k in range(5)
    ]
    for coast in (False, True):
        tracker = Tracker(load_config("fastpoly", {"motion.coast": coast}))
        for k, obj in enumerate(start):
            tracker.step(0.5 * k, frame([obj]))
        tracker.step(2.5, Boxes.empty())  # predicted with a and w: the first miss
        before = tracker.table.x[0].copy()
        tracker.step(3.0, Boxes.empty())  # the second missed frame: coasting (or not)
        after = tracker.table.x[0]
        a, w = after[3], after[5]
        if coast:
            assert a == 0.0 and w == 0.0
            np.testing.assert_allclose(after[2], before[2])  # speed kept
        else:
            assert a == before[3] and w == before[5] and (a != 0.0 or w != 0.0)


@pytest.mark.parametrize("warmup", [True, False])
def test_delayed_birth_with_min_hit(warmup):
    config = load_config("easypoly", {"lifecycle.min_hit": 3, "lifecycle.warmup": warmup})
    tracker = Tracker(config)
    first = []  # first frame each id is output
    for k in range(8):
        objects = [(0.0, 0.0, 0.0, 0.0, 0.0, "car")]
        if k >= 4:
            objects.append((30.0, 0.0, 0.0, 0.0, 0.0, "car"))
        out = tracker.step(0.5 * k, frame(objects))
        for i in out.ids.tolist():
            if i not in [f[0] for f in first]:
                first.append((i, k))
    # the car present from frame 0 is confirmed at birth in the warm-up, else at its 3rd hit
    assert first == [(0, 0 if warmup else 2), (1, 6)]


def test_tentative_track_dies_at_its_first_miss():
    config = load_config("easypoly", {"lifecycle.min_hit": 2, "lifecycle.warmup": False})
    tracker = Tracker(config)
    tracker.step(0.0, frame([(0.0, 0.0, 0.0, 0.0, 0.0, "car")]))
    assert tracker.num_tracks == 1
    tracker.step(0.5, Boxes.empty())
    assert tracker.num_tracks == 0


def test_class_is_fixed_per_track(config):
    tracker = Tracker(config)
    labels: dict[int, set[int]] = {}
    for k in range(8):
        name = "car" if k < 3 else "truck"  # same place, the detector changes its mind
        out = tracker.step(0.5 * k, frame([(0.0, 0.0, 0.0, 0.0, 0.0, name)]))
        for i, lab in zip(out.ids.tolist(), out.boxes.label.tolist(), strict=True):
            labels.setdefault(i, set()).add(lab)
        if k == 3:  # the car track coasts (punish_num) beside the new truck track
            assert sorted(out.ids.tolist()) == [0, 1]
    assert labels == {0: {CLASS_ID["car"]}, 1: {CLASS_ID["truck"]}}


def test_empty_frames(config):
    tracker = Tracker(config)
    out = tracker.step(0.0, Boxes.empty())
    assert len(out) == 0 and out.boxes.center.shape == (0, 3)
    tracker.step(0.5, frame([(0.0, 0.0, 0.0, 0.0, 0.0, "car")]))
    tracker.step(1.0, Boxes.empty())
    out = tracker.step(1.5, frame([(0.0, 0.0, 0.0, 0.0, 0.0, "car")]))
    assert out.ids.tolist() == [0]


def test_ids_unique_and_dt_from_timestamps(config):
    rng = np.random.default_rng(3)
    tracker = Tracker(config)
    times = np.cumsum(rng.uniform(0.2, 1.0, 30))  # irregular frame spacing
    ids_per_object = [set() for _ in range(5)]
    for t in times:
        objects = [(20.0 * j + 3.0 * t, 6.0 * j, 0.0, 3.0, 0.0, "car") for j in range(5)]
        objects += [(-20.0, 5.0 + 3.0 * j - 1.0 * t, -np.pi / 2, 0, -1.0, "pedestrian")
                    for j in range(2)]  # fmt: skip
        out = tracker.step(float(t), frame(objects))
        assert len(np.unique(out.ids)) == len(out.ids)
        for j in range(5):
            ids_per_object[j].add(track_id_near(out, 20.0 * j + 3.0 * t, 6.0 * j))
    assert all(len(s) == 1 and None not in s for s in ids_per_object)
    assert len(set().union(*ids_per_object)) == 5


def test_reset_and_bad_timestamps(config):
    tracker = Tracker(config)
    tracker.step(1.0, frame([(0.0, 0.0, 0.0, 0.0, 0.0, "car")]))
    with pytest.raises(InputError, match="timestamps must increase"):
        tracker.step(1.0, Boxes.empty())
    tracker.reset()
    assert tracker.num_tracks == 0 and tracker.num_ids_issued == 0
    out = tracker.step(0.0, frame([(5.0, 0.0, 0.0, 0.0, 0.0, "car")]))
    assert out.ids.tolist() == [0]


def test_unknown_classes_and_low_scores_are_dropped():
    tracker = Tracker(load_config("easypoly"))
    boxes = frame([(0.0, 0.0, 0.0, 0.0, 0.0, "car"), (9.0, 0.0, 0.0, 0.0, 0.0, "car")])
    boxes = boxes.replace(
        label=np.array([CLASS_ID["cyclist"], CLASS_ID["car"]]), score=np.array([0.9, 0.05])
    )
    before = boxes.center.copy()
    assert len(tracker.step(0.0, boxes)) == 0
    np.testing.assert_array_equal(boxes.center, before)  # input not modified


@pytest.mark.parametrize("matcher", ["hungarian", "greedy", "mnn", "dto"])
def test_every_matcher_tracks(matcher):
    config = load_config("fastpoly", {"association.matcher": matcher})
    tracker = Tracker(config)
    for k in range(10):
        t = 0.5 * k
        out = tracker.step(t, frame([(2.0 * t, 0.0, 0.0, 2.0, 0.0, "car"),
                                     (2.0 * t, 8.0, 0.0, 2.0, 0.0, "car")]))  # fmt: skip
    assert sorted(out.ids.tolist()) == [0, 1]


@pytest.mark.parametrize(
    "overrides",
    [
        {"motion.model": {"default": "ca", "pedestrian": "cv", "truck": "bicycle"}},
        {"motion.measure_velocity": False, "association.stage2.enabled": False},
        {"preprocess.nms.enabled": False, "filter.size.mode": "mean", "filter.size.window": 5},
    ],
)
def test_mixed_models_and_options_track(overrides):
    tracker = Tracker(load_config("easypoly", overrides))
    for k in range(12):
        t = 0.5 * k
        objects = [
            (4.0 * t, 0.0, 0.0, 4.0, 0.0, "car"),
            (0.0, 10 + t, np.pi / 2, 0, 1.0, "pedestrian"),
            (-20.0 + 3.0 * t, -10.0, 0.0, 3.0, 0.0, "truck"),
        ]
        out = tracker.step(t, frame(objects))
    assert sorted(out.ids.tolist()) == [0, 1, 2]
    by_label = dict(zip(out.boxes.label.tolist(), out.boxes.velocity.tolist(), strict=True))
    np.testing.assert_allclose(by_label[CLASS_ID["car"]], [4.0, 0.0], atol=0.5)
    np.testing.assert_allclose(by_label[CLASS_ID["truck"]], [3.0, 0.0], atol=0.5)
