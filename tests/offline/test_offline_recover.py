"""Offline recovery of unused detections before a track's first box and after its last one."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID
from easypoly.config import load_config
from easypoly.offline import OfflineParams, RecoverParams, postprocess, recover
from easypoly.pipeline import run_scene
from easypoly.pipeline.scene import SceneInput
from easypoly.tracks import TrackBoxes

CAR, PED = CLASS_ID["car"], CLASS_ID["pedestrian"]
TIMES = 0.5 * np.arange(8)
GATE = np.full(len(CLASS_ID), 2.0)


def dets(rows):
    """Boxes from rows ``(x, y, score, label)``; car-sized, moving +x at 10 m/s."""
    n = len(rows)
    return Boxes.from_arrays(
        center=[[r[0], r[1], 1.0] for r in rows],
        size=np.tile([1.9, 4.5, 1.6], (n, 1)),
        yaw=np.zeros(n),
        velocity=np.tile([10.0, 0.0], (n, 1)),
        score=[r[2] for r in rows],
        label=[r[3] for r in rows],
    )


def car_at(f, y=0.0, score=0.1, label=CAR):
    return (10.0 + 5.0 * f, y, score, label)


def one_track_from(first, detections, used_at=None):
    """The output rows of a track with id 5 on detection 0 of each frame from ``first`` on."""
    rows = [f for f in range(len(detections)) if f >= first]
    boxes = Boxes.concat([detections[f].take([0]) for f in rows])
    used = [np.array([0] if f >= first else [], np.int64) for f in range(len(detections))]
    if used_at is not None:
        used = used_at
    return boxes, np.full(len(rows), 5), np.array(rows), used


def test_walks_back_to_the_first_detection_and_stops_at_the_scene_start():
    detections = [dets([car_at(f, score=0.02 if f < 3 else 0.9)]) for f in range(8)]
    boxes, ids, frame, used = one_track_from(3, detections)
    found = recover(boxes, ids, frame, detections, used, TIMES, RecoverParams(8, 0, GATE))
    assert sorted(found.frame.tolist()) == [0, 1, 2]
    assert np.all(found.ids == 5)
    np.testing.assert_allclose(np.sort(found.boxes.center[:, 0]), [10.0, 15.0, 20.0])


def test_head_limit_gate_class_and_score_floor_are_respected():
    detections = [dets([car_at(f)]) for f in range(8)]
    boxes, ids, frame, used = one_track_from(5, detections)
    found = recover(boxes, ids, frame, detections, used, TIMES, RecoverParams(2, 0, GATE))
    assert sorted(found.frame.tolist()) == [3, 4]
    floor = RecoverParams(8, 0, GATE, min_score=0.5)
    assert recover(boxes, ids, frame, detections, used, TIMES, floor).ids.size == 0
    far = [dets([car_at(f, y=3.0 if f < 5 else 0.0)]) for f in range(8)]
    found = recover(boxes, ids, frame, far, used, TIMES, RecoverParams(8, 0, GATE))
    assert found.ids.size == 0  # 3 m off the predicted centre, beyond the 2 m gate
    other = [dets([car_at(f, label=PED if f < 5 else CAR)]) for f in range(8)]
    assert recover(boxes, ids, frame, other, used, TIMES, RecoverParams(8, 0, GATE)).ids.size == 0


def test_a_miss_is_crossed_only_up_to_max_miss():
    rows = [[car_at(f)] if f not in (3,) else [] for f in range(8)]
    detections = [dets(r) for r in rows]
    boxes, ids, frame, used = one_track_from(4, detections)
    crossed = recover(boxes, ids, frame, detections, used, TIMES, RecoverParams(8, 0, GATE, 0, 1))
    assert sorted(crossed.frame.tolist()) == [0, 1, 2]
    stopped = recover(boxes, ids, frame, detections, used, TIMES, RecoverParams(8, 0, GATE, 0, 0))
    assert stopped.ids.size == 0


def test_used_and_duplicate_detections_are_not_taken():
    # track 9 holds the object in frames 0-2 (a fragment of it); frame 2 also has a 0.5 m
    # duplicate of its detection that no track used
    detections = [dets([car_at(f)]) for f in range(8)]
    detections[2] = dets([car_at(2), (20.5, 0.0, 0.3, CAR)])
    boxes, ids, frame, used = one_track_from(3, detections)
    boxes = Boxes.concat([boxes, *(detections[f].take([0]) for f in range(3))])
    ids = np.concatenate([ids, [9, 9, 9]])
    frame = np.concatenate([frame, [0, 1, 2]])
    used[:3] = [np.array([0])] * 3
    found = recover(boxes, ids, frame, detections, used, TIMES, RecoverParams(8, 0, GATE))
    assert found.ids.size == 0


def test_two_tracks_claim_nearest_first_and_never_share_a_detection():
    rows = [[car_at(f, y=0.0), car_at(f, y=1.5)] for f in range(8)]
    detections = [dets(r) for r in rows]
    detections[2] = dets([car_at(2, y=1.4)])  # one detection in reach of both tracks
    boxes = Boxes.concat([detections[f].take([0, 1]) for f in range(3, 8)])
    ids = np.tile([1, 2], 5)
    frame = np.repeat(np.arange(3, 8), 2)
    used = [np.array([0, 1]) if f >= 3 else np.zeros(0, np.int64) for f in range(8)]
    params = RecoverParams(1, 0, GATE, max_miss=0)
    found = recover(boxes, ids, frame, detections, used, TIMES, params)
    assert found.ids.tolist() == [2] and found.frame.tolist() == [2]


def test_tail_walks_forward():
    detections = [dets([car_at(f)]) for f in range(8)]
    boxes, ids, frame, used = one_track_from(0, detections)
    keep = frame <= 4
    boxes, ids, frame = boxes.take(keep), ids[keep], frame[keep]
    used = [u if f <= 4 else np.zeros(0, np.int64) for f, u in enumerate(used)]
    found = recover(boxes, ids, frame, detections, used, TIMES, RecoverParams(0, 2, GATE))
    assert sorted(found.frame.tolist()) == [5, 6]


def test_postprocess_needs_the_detections():
    tb = TrackBoxes(dets([car_at(0)]), np.array([0]))
    params = OfflineParams(recover=RecoverParams(4, 0, GATE))
    with pytest.raises(ValueError, match="detections"):
        postprocess([tb], np.zeros(1), params)


def test_the_pipeline_recovers_the_weak_start_of_a_track():
    """A car whose first three detections fall under the score filter: online its track starts
    at frame 3; offline with recovery it covers the whole scene at one track score (frame
    weight 0)."""
    detections = tuple(dets([car_at(f, score=0.05 if f < 3 else 0.8)]) for f in range(8))
    scene = SceneInput("s", tuple(f"t{f}" for f in range(8)), TIMES, detections)
    base = {"offline.enabled": True, "offline.rescore.frame_weight": 0.0}
    plain = run_scene(load_config("easypoly", {**base, "offline.recover.enabled": False}), scene)
    assert [len(t) for t in plain.tracks] == [0, 0, 0, 1, 1, 1, 1, 1]
    config = load_config("easypoly", base)
    result = run_scene(config, scene)
    assert [len(t) for t in result.tracks] == [1] * 8
    assert len({int(t.ids[0]) for t in result.tracks}) == 1
    np.testing.assert_allclose([t.boxes.center[0, 0] for t in result.tracks], 10 + 5 * np.arange(8))
    assert len({round(float(t.boxes.score[0]), 9) for t in result.tracks}) == 1


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 4), st.integers(0, 4))
def test_recovered_boxes_are_free_detections_outside_each_track_and_never_shared(seed, head, tail):
    rng = np.random.default_rng(seed)
    n_frames = 8

    def random_det():
        label = CAR if rng.random() < 0.7 else PED
        return (rng.uniform(0, 30), rng.uniform(-4, 4), rng.uniform(0, 1), label)

    detections = [dets([random_det() for _ in range(rng.integers(0, 6))]) for _ in range(n_frames)]
    rows, used = [], [np.zeros(0, np.int64) for _ in range(n_frames)]
    for f, d in enumerate(detections):
        for i in np.flatnonzero(rng.random(len(d)) < 0.4):
            rows.append((f, int(rng.integers(0, 3)), d.take([i])))
            used[f] = np.append(used[f], i)
    # one box per (track, frame): the first one of each pair is kept
    seen, kept = set(), []
    for f, k, box in rows:
        if (f, k) not in seen:
            seen.add((f, k))
            kept.append((f, k, box))
    if not kept:
        return
    frame = np.array([f for f, _, _ in kept])
    ids = np.array([k for _, k, _ in kept])
    boxes = Boxes.concat([b for _, _, b in kept])
    params = RecoverParams(head, tail, GATE, max_miss=int(rng.integers(0, 3)))
    found = recover(boxes, ids, frame, detections, used, TIMES, params)
    pairs = set(zip(found.frame.tolist(), found.boxes.center[:, 0].tolist(), strict=True))
    assert len(pairs) == found.ids.size  # no detection taken twice
    for k in np.unique(found.ids):
        mine = found.frame[found.ids == k]
        assert np.unique(mine).size == mine.size
        span = frame[ids == k]
        before, after = mine[mine < span.min()], mine[mine > span.max()]
        assert before.size + after.size == mine.size
        assert np.all(before >= span.min() - head) and np.all(after <= span.max() + tail)
    for f, x in pairs:
        d = detections[f]
        hit = np.flatnonzero(d.center[:, 0] == x)
        assert hit.size and not np.isin(hit, used[f]).all()


def test_a_used_detection_is_not_taken_even_far_from_its_tracks_box():
    # track 9 used frame 2's detection, but its output box (a filtered state) lies 2.5 m away
    detections = [dets([car_at(f)]) for f in range(8)]
    boxes, ids, frame, used = one_track_from(3, detections)
    shifted = detections[2].take([0])
    shifted = shifted.replace(center=shifted.center + [0.0, 2.5, 0.0])
    boxes = Boxes.concat([boxes, shifted])
    ids, frame = np.concatenate([ids, [9]]), np.concatenate([frame, [2]])
    used[2] = np.array([0])
    params = RecoverParams(8, 0, GATE, max_miss=0)
    assert recover(boxes, ids, frame, detections, used, TIMES, params).ids.size == 0
    used[2] = np.zeros(0, np.int64)  # not marked used: the walk takes it
    assert 2 in recover(boxes, ids, frame, detections, used, TIMES, params).frame
