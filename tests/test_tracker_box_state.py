"""Tracker with a motion model that filters the box (cv_box): z, w, l, h from the state; and
``TrackBoxes.detection``, the input index of each track's detection."""

from __future__ import annotations

import numpy as np

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID
from easypoly.config import load_config
from easypoly.motion import CVBox
from easypoly.tracker import Tracker

CAR = CLASS_ID["car"]


def _frame(xyz, wlh, score, label=CAR) -> Boxes:
    xyz = np.atleast_2d(np.asarray(xyz, dtype=float))
    n = xyz.shape[0]
    return Boxes.from_arrays(
        xyz,
        np.tile(wlh, (n, 1)),
        np.zeros(n),
        score=np.asarray(score, dtype=float).reshape(n),
        label=np.full(n, label),
    )


def test_cv_box_tracks_take_z_and_size_from_the_filter():
    config = load_config("ab3dmot")
    tracker = Tracker(config)
    model = config.motion.build("car")
    assert isinstance(model, CVBox)
    heights = [1.5, 1.9, 1.7]
    for f, h in enumerate(heights):
        out = tracker.step(0.1 * f, _frame([2.0 * f, 0.0, 0.5 + 0.1 * f], [1.8, 4.2, h], [3.0]))
    assert len(out) == 1  # warm-up: confirmed at birth in the first min_hit frames
    # AB3DMOT's per-frame filter on h (Q = R = 1, P0 = 10), not the size filter's mean / median
    p, est = 10.0, heights[0]
    for h in heights[1:]:
        p += 1.0
        k = p / (p + 1.0)
        est, p = est + k * (h - est), (1 - k) * p
    np.testing.assert_allclose(out.boxes.size[0, 2], est, rtol=1e-9)
    assert abs(out.boxes.center[0, 2] - 0.7) < 0.1
    # a predicted frame moves z by the filtered vertical velocity, like x
    z_before = out.boxes.center[0, 2]
    out = tracker.step(0.3, Boxes.empty())
    assert out.boxes.center[0, 2] > z_before and not out.matched[0]


def test_detection_index_refers_to_the_input_rows():
    config = load_config("kitti")  # score filter and NMS drop and reorder rows
    tracker = Tracker(config)
    ped, car = CLASS_ID["pedestrian"], CAR
    first = Boxes.concat(
        [
            _frame([[10.0, 0.0, 0.8]], [0.6, 0.8, 1.7], [0.9], label=ped),
            _frame([[0.0, 5.0, 0.8]], [1.8, 4.2, 1.6], [0.01]),  # below the car threshold
            _frame([[0.0, 0.0, 0.8]], [1.8, 4.2, 1.6], [0.95]),
        ]
    )
    out = tracker.step(0.0, first)
    got = dict(zip(out.boxes.label.tolist(), out.detection.tolist(), strict=True))
    assert got == {ped: 0, car: 2}
    out = tracker.step(0.1, _frame([[0.1, 0.0, 0.8]], [1.8, 4.2, 1.6], [0.9]))
    got = dict(zip(out.boxes.label.tolist(), out.detection.tolist(), strict=True))
    assert got[car] == 0 and got.get(ped, -1) == -1
    assert np.array_equal(out.detection >= 0, out.matched)
    assert np.array_equal(out.take(np.array([0])).detection, out.detection[:1])
