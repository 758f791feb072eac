"""Offline post-processing of one scene: each step on hand-built tracks, and invariants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.boxes import Boxes, wrap_angle
from easypoly.classes import CLASS_ID
from easypoly.offline import OfflineParams, SmoothingParams, postprocess, rts_constant_velocity
from easypoly.tracks import TrackBoxes

CAR = CLASS_ID["car"]
SMOOTH = SmoothingParams(
    accel_noise={"car": 1.5, "pedestrian": 0.8},
    position_std={"car": 0.3, "pedestrian": 0.2},
    yaw_accel_noise={"car": 0.4, "pedestrian": 1.0},
    yaw_std={"car": 0.1, "pedestrian": 0.3},
    z_accel_noise=0.1,
    z_std=0.2,
)


def scene(rows, n_frames):
    """Frames from rows ``(frame, id, x, y, yaw, score, matched)``; z 1, car-sized boxes."""
    out = []
    for f in range(n_frames):
        mine = [r for r in rows if r[0] == f]
        n = len(mine)
        out.append(
            TrackBoxes(
                Boxes.from_arrays(
                    center=[[r[2], r[3], 1.0] for r in mine],
                    size=np.tile([1.9, 4.5, 1.6], (n, 1)),
                    yaw=[r[4] for r in mine],
                    velocity=np.zeros((n, 2)),
                    score=[r[5] for r in mine],
                    label=np.full(n, CAR),
                ),
                np.array([r[1] for r in mine], dtype=np.int64),
                np.array([r[6] for r in mine], dtype=bool),
            )
        )
    return out


def by_key(frames):
    """{(frame, id): (x, y, yaw, score, matched)} of a scene's output."""
    out = {}
    for f, tb in enumerate(frames):
        for i in range(len(tb)):
            key = (f, int(tb.ids[i]))
            assert key not in out
            b = tb.boxes
            out[key] = (*b.center[i, :2], b.yaw[i], b.score[i], bool(tb.matched[i]))
    return out


def straight_track(track_id, n, rng, noise=0.3, matched=None):
    return [
        (f, track_id, 2.0 * f + rng.normal(0, noise), -1.0 + rng.normal(0, noise), 0.1, 0.8,
         True if matched is None else matched[f])
        for f in range(n)
    ]  # fmt: skip


def test_everything_off_gives_the_input_back_sorted_by_id():
    rng = np.random.default_rng(0)
    rows = straight_track(7, 6, rng) + straight_track(3, 4, rng, matched=[1, 0, 1, 0])
    frames = scene(rows, 6)
    out = postprocess(frames, 0.5 * np.arange(6), OfflineParams())
    assert by_key(out) == by_key(frames)
    assert all(np.all(np.diff(tb.ids) > 0) for tb in out)


def test_smoothing_keeps_ids_and_matched_and_equals_the_smoother_on_matched_boxes():
    rng = np.random.default_rng(1)
    matched = [True, True, False, True, False, True, True, False]  # ends with a prediction
    rows = straight_track(0, 8, rng, matched=matched) + straight_track(1, 5, rng)
    frames = scene(rows, 8)
    times = np.cumsum(rng.uniform(0.3, 0.7, 8))
    out = postprocess(frames, times, OfflineParams(smoothing=SMOOTH))
    before, after = by_key(frames), by_key(out)
    assert after.keys() == before.keys()
    assert all(after[k][4] == before[k][4] for k in before)
    x = np.array([before[(f, 0)][0] for f in range(8)])
    ref, rate = rts_constant_velocity(x[None], np.array([matched]), times[None], [1.5], [0.3],
                                      20.0)  # fmt: skip
    np.testing.assert_allclose([after[(f, 0)][0] for f in range(8)], ref[0], atol=1e-12)
    np.testing.assert_allclose([tb.boxes.velocity[0, 0] for tb in out], rate[0], atol=1e-12)


def test_smoothing_reduces_the_error_of_a_noisy_straight_track():
    rng = np.random.default_rng(2)
    rows = straight_track(0, 40, rng, noise=0.4)
    out = postprocess(scene(rows, 40), 0.5 * np.arange(40), OfflineParams(smoothing=SMOOTH))
    truth = 2.0 * np.arange(40)
    raw = np.array([r[2] for r in rows]) - truth
    smooth = np.array([tb.boxes.center[0, 0] for tb in out]) - truth
    assert np.sqrt(np.mean(smooth**2)) < 0.6 * np.sqrt(np.mean(raw**2))
    np.testing.assert_allclose(np.median([tb.boxes.velocity[0, 0] for tb in out]), 4.0, atol=0.1)


def test_heading_smoothed_across_plus_minus_pi():
    rng = np.random.default_rng(3)
    truth = wrap_angle(np.pi - 0.5 + 0.05 * np.arange(20))  # turns through +pi
    rows = [(f, 0, 0.0, 0.0, truth[f] + rng.normal(0, 0.05), 0.9, True) for f in range(20)]
    out = postprocess(scene(rows, 20), 0.5 * np.arange(20), OfflineParams(smoothing=SMOOTH))
    yaw = np.array([tb.boxes.yaw[0] for tb in out])
    assert np.all((yaw >= -np.pi) & (yaw < np.pi))
    assert np.abs(wrap_angle(yaw - truth)).max() < 0.1
    assert np.abs(yaw).min() > 2.5  # never averaged through 0


def test_gaps_up_to_max_gap_are_filled_linearly_in_time_with_a_lower_score():
    rows = [
        (0, 0, 0.0, 0.0, 3.0, 0.8, True), (1, 0, 1.0, 0.0, 3.0, 0.6, False),
        (5, 0, 9.0, 4.0, -3.0, 0.9, True),  # gap of 3 frames (2, 3, 4), heading across pi
        (0, 1, 5.0, 5.0, 0.0, 0.5, True), (5, 1, 5.0, 5.0, 0.0, 0.5, True),  # gap of 4
    ]  # fmt: skip
    times = np.array([0.0, 0.5, 1.0, 1.2, 2.0, 3.0])
    out = by_key(postprocess(scene(rows, 6), times, OfflineParams(max_gap=3, gap_score_scale=0.5)))
    assert sorted(k for k in out if k[1] == 0) == [(f, 0) for f in range(6)]
    assert sorted(k for k in out if k[1] == 1) == [(0, 1), (5, 1)]
    for f in (2, 3, 4):
        w = (times[f] - 0.5) / 2.5
        x, y, yaw, score, matched = out[(f, 0)]
        np.testing.assert_allclose([x, y], [1.0 + 8.0 * w, 4.0 * w])
        arc = 2.0 * np.pi - 6.0  # shortest way from 3.0 to -3.0 is through +pi
        np.testing.assert_allclose(wrap_angle(yaw - (3.0 + arc * w)), 0.0, atol=1e-12)
        assert score == pytest.approx(0.3) and matched is False
    assert out[(1, 0)][4] is False and out[(5, 0)][4] is True


def test_gap_filled_boxes_take_the_smoothed_values():
    rng = np.random.default_rng(4)
    rows = [r for r in straight_track(0, 10, rng) if r[0] not in (4, 5)]
    times = 0.5 * np.arange(10)
    out = postprocess(scene(rows, 10), times, OfflineParams(smoothing=SMOOTH, max_gap=2))
    valid = np.isin(np.arange(10), [0, 1, 2, 3, 6, 7, 8, 9])
    x = np.zeros(10)
    x[valid] = [r[2] for r in rows]
    ref, _ = rts_constant_velocity(x[None], valid[None], times[None], [1.5], [0.3], 20.0)
    np.testing.assert_allclose([tb.boxes.center[0, 0] for tb in out], ref[0], atol=1e-12)
    assert [bool(tb.matched[0]) for tb in out] == valid.tolist()


def test_pruning_needs_both_a_short_track_and_a_low_score():
    rows = [
        (0, 0, 0.0, 0.0, 0.0, 0.05, True),  # 1 matched, low score: pruned
        (0, 1, 9.0, 0.0, 0.0, 0.50, True),  # 1 matched, high score: kept
        (0, 2, 0.0, 9.0, 0.0, 0.05, True), (1, 2, 0.0, 9.0, 0.0, 0.05, True),  # 2 matched: kept
        (1, 3, 5.0, 5.0, 0.0, 0.05, True), (2, 3, 5.0, 5.0, 0.0, 0.9, False),  # pruned
    ]  # fmt: skip
    out = postprocess(
        scene(rows, 3), np.arange(3.0), OfflineParams(prune_min_length=2, prune_min_score=0.1)
    )
    assert {k[1] for k in by_key(out)} == {1, 2}
    everything = postprocess(
        scene(rows[:1], 3), np.arange(3.0), OfflineParams(prune_min_length=2, prune_min_score=0.1)
    )
    assert [len(tb) for tb in everything] == [0, 0, 0]


def test_trimmed_tails_keep_the_track_ranking():
    """The predicted boxes after a track's last match go; with rescore "output", every kept box
    carries the mean score of all the boxes the tracker output, trimmed ones included, so the
    evaluations rank the tracks as they would the online output."""
    rows = [
        (0, 0, 0.0, 0.0, 0.0, 0.9, True), (1, 0, 1.0, 0.0, 0.0, 0.9, True),
        (2, 0, 2.0, 0.0, 0.0, 0.3, False), (3, 0, 3.0, 0.0, 0.0, 0.1, False),  # tail: goes
        (0, 1, 9.0, 9.0, 0.0, 0.5, True), (1, 1, 9.0, 9.0, 0.0, 0.2, False),  # inner gap:
        (2, 1, 9.0, 9.0, 0.0, 0.6, True),  # stays
    ]  # fmt: skip
    out = by_key(postprocess(scene(rows, 4), np.arange(4.0),
                             OfflineParams(trim_tail=True, rescore="output")))  # fmt: skip
    assert sorted(out) == [(0, 0), (0, 1), (1, 0), (1, 1), (2, 1)]
    np.testing.assert_allclose([out[(f, 0)][3] for f in (0, 1)], (0.9 + 0.9 + 0.3 + 0.1) / 4)
    np.testing.assert_allclose([out[(f, 1)][3] for f in (0, 1, 2)], (0.5 + 0.2 + 0.6) / 3)
    kept = by_key(postprocess(scene(rows, 4), np.arange(4.0), OfflineParams()))
    assert len(kept) == len(rows)


@pytest.mark.parametrize(
    ("mode", "expected"),
    [("mean", 0.6), ("max", 0.8), ("length", 0.6 * (1 - np.exp(-2 / 4.0))), ("none", None)],
)
def test_rescoring_gives_every_box_the_track_score_of_its_matched_boxes(mode, expected):
    rows = [
        (0, 0, 0.0, 0.0, 0.0, 0.4, True), (1, 0, 1.0, 0.0, 0.0, 0.1, False),
        (2, 0, 2.0, 0.0, 0.0, 0.8, True), (0, 1, 9.0, 9.0, 0.0, 0.3, False),
    ]  # fmt: skip
    out = by_key(postprocess(scene(rows, 3), np.arange(3.0),
                             OfflineParams(rescore=mode, rescore_length_scale=4.0)))  # fmt: skip
    scores = [out[(f, 0)][3] for f in range(3)]
    if expected is None:
        assert scores == [0.4, 0.1, 0.8] and out[(0, 1)][3] == 0.3
    else:
        np.testing.assert_allclose(scores, expected)
        # a track without matched boxes is scored from all of its boxes (and n = 0)
        assert out[(0, 1)][3] == pytest.approx(0.0 if mode == "length" else 0.3)


@pytest.mark.parametrize("weight", [0.0, 0.25, 1.0])
def test_frame_weight_blends_the_track_score_with_each_box_score_geometrically(weight):
    """track^(1 - a) x own^a: the ranking within a track survives (a predicted box stays below
    its track's matched ones), and a = 1 keeps the tracker's scores."""
    rows = [
        (0, 0, 0.0, 0.0, 0.0, 0.4, True), (1, 0, 1.0, 0.0, 0.0, 0.1, False),
        (2, 0, 2.0, 0.0, 0.0, 0.8, True),
    ]  # fmt: skip
    params = OfflineParams(rescore="mean", rescore_frame_weight=weight)
    out = by_key(postprocess(scene(rows, 3), np.arange(3.0), params))
    own = np.array([0.4, 0.1, 0.8])
    np.testing.assert_allclose(
        [out[(f, 0)][3] for f in range(3)], 0.6 ** (1 - weight) * own**weight
    )


def test_frame_weight_outside_the_unit_interval_is_refused():
    with pytest.raises(ValueError, match="rescore_frame_weight must lie in"):
        OfflineParams(rescore="mean", rescore_frame_weight=1.5)


def test_extended_heads_go_back_at_the_first_box_velocity_and_stop_at_the_scene_start():
    rows = [(f, 4, 2.0 * f, -1.0, 0.1, 0.8, True) for f in range(3, 7)]
    rows += [(f, 9, 5.0, 5.0, 0.2, 0.6, True) for f in range(1, 4)]
    frames = scene(rows, 7)
    frames = [
        TrackBoxes(tb.boxes.replace(velocity=np.where(tb.ids[:, None] == 4, [4.0, 0.0], 0.0)),
                   tb.ids, tb.matched)
        for tb in frames
    ]  # fmt: skip
    times = 0.5 * np.arange(7)
    out = by_key(postprocess(frames, times, OfflineParams(extend_head=2)))
    before = by_key(frames)
    assert {k: v for k, v in out.items() if k in before} == before
    added = {k: v for k, v in out.items() if k not in before}
    # track 4 starts at frame 3 (x 6, vx 4 m/s): x 4 at frame 2, 2 at frame 1; track 9 starts
    # at frame 1 and gets only frame 0; the added boxes are predictions with the first score
    assert sorted(added) == [(0, 9), (1, 4), (2, 4)]
    np.testing.assert_allclose([added[(2, 4)][0], added[(1, 4)][0]], [4.0, 2.0])
    assert added[(0, 9)][:4] == pytest.approx((5.0, 5.0, 0.2, 0.6))
    assert not any(v[4] for v in added.values())
    assert all(
        np.all(np.diff(tb.ids) > 0)
        for tb in postprocess(frames, times, OfflineParams(extend_head=2))
    )


def test_empty_frames_and_single_box_tracks():
    params = OfflineParams(smoothing=SMOOTH, max_gap=3, prune_min_length=2, rescore="mean")
    empty = scene([], 4)
    assert [len(tb) for tb in postprocess(empty, np.arange(4.0), params)] == [0, 0, 0, 0]
    assert postprocess([], np.zeros(0), params) == ()
    rows = [(2, 5, 3.0, 4.0, 0.5, 0.7, True), (0, 6, -3.0, 1.0, -0.5, 0.9, False)]
    frames = scene(rows, 4)
    frames[2] = TrackBoxes(
        frames[2].boxes.replace(velocity=np.array([[1.5, -2.0]])), frames[2].ids, frames[2].matched
    )
    out = postprocess(frames, np.arange(4.0), params)
    assert [len(tb) for tb in out] == [1, 0, 1, 0]
    assert out[2].ids.tolist() == [5]
    np.testing.assert_allclose(out[2].boxes.center, frames[2].boxes.center)
    np.testing.assert_allclose(out[2].boxes.velocity, [[1.5, -2.0]])  # the tracker's, kept
    np.testing.assert_allclose(out[2].boxes.yaw, [0.5])
    assert out[0].ids.tolist() == [6] and out[0].boxes.score[0] == pytest.approx(0.9)


def test_bad_input():
    rows = [(0, 1, 0.0, 0.0, 0.0, 0.5, True), (0, 1, 1.0, 0.0, 0.0, 0.5, True)]
    with pytest.raises(ValueError, match="twice in one frame"):
        postprocess(scene(rows, 1), np.zeros(1), OfflineParams())
    with pytest.raises(ValueError, match="strictly increasing"):
        postprocess(scene([], 2), np.zeros(2), OfflineParams())
    with pytest.raises(ValueError, match="timestamps of shape"):
        postprocess(scene([], 2), np.zeros(3), OfflineParams())
    with pytest.raises(ValueError, match="unknown rescore mode"):
        OfflineParams(rescore="median")
    ped = SmoothingParams({"pedestrian": 1.0}, {"pedestrian": 1.0}, {"pedestrian": 1.0},
                          {"pedestrian": 1.0})  # fmt: skip
    with pytest.raises(ValueError, match="accel_noise has no value for car"):
        postprocess(scene(rows[:1], 1), np.zeros(1), OfflineParams(smoothing=ped))


@st.composite
def scenes(draw):
    n_frames = draw(st.integers(1, 12))
    keys = draw(st.sets(st.tuples(st.integers(0, n_frames - 1), st.integers(0, 6)), max_size=40))
    rows = [
        (f, i, draw(st.floats(-50, 50)), draw(st.floats(-50, 50)), draw(st.floats(-3.14, 3.14)),
         draw(st.floats(0, 1)), draw(st.booleans()))
        for f, i in sorted(keys)
    ]  # fmt: skip
    steps = draw(st.lists(st.floats(0.05, 2.0), min_size=n_frames, max_size=n_frames))
    params = OfflineParams(
        smoothing=draw(st.sampled_from([None, SMOOTH])),
        max_gap=draw(st.integers(0, 4)),
        prune_min_length=draw(st.integers(0, 3)),
        prune_min_score=draw(st.floats(0, 1)),
        rescore=draw(st.sampled_from(["none", "mean", "max", "length"])),
    )
    return scene(rows, n_frames), np.cumsum(steps), params


@settings(max_examples=60, deadline=None)
@given(scenes())
def test_no_box_outside_a_track_span_and_frame_id_pairs_stay_unique(case):
    frames, times, params = case
    out = postprocess(frames, times, params)
    assert len(out) == len(frames)
    before, after = by_key(frames), by_key(out)  # by_key asserts (frame, id) unique
    span = {}
    for f, i in before:
        lo, hi = span.get(i, (f, f))
        span[i] = (min(lo, f), max(hi, f))
    for f, i in after:
        assert i in span and span[i][0] <= f <= span[i][1]
        if (f, i) not in before:
            assert after[(f, i)][4] is False  # filled boxes are never matched
    survivors = {i for _, i in after}
    assert {k for k in before if k[1] in survivors} <= after.keys()
    for tb in out:
        assert np.isfinite(tb.boxes.center).all() and np.isfinite(tb.boxes.score).all()
        assert np.isfinite(tb.boxes.velocity).all() and np.isfinite(tb.boxes.yaw).all()
