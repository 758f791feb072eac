"""``box2d="detection"``: result 2D boxes are those of each track's last matched detection."""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.config import load_config
from easypoly.datasets.kitti.calib import KittiCalibration
from easypoly.datasets.kitti.files import KittiObjects
from easypoly.datasets.kitti.run import track_sequence
from easypoly.tracker import Tracker

P2 = np.array([[700.0, 0, 600, 0], [0, 700, 180, 0], [0, 0, 1, 0]])
CALIB = KittiCalibration(P2, np.eye(3), np.hstack([np.eye(3), np.zeros((3, 1))]))


def _detections() -> KittiObjects:
    """One car driving away (frames 0, 1, 2 and 4; frame 3 missed) plus a cyclist at frame 0,
    with 2D boxes that are not projections (frame f: x1 = 100 f + row)."""
    frames = [0, 0, 1, 2, 4]
    types = ["Car", "Cyclist", "Car", "Car", "Car"]
    z = [10.0, 20.0, 10.5, 11.0, 12.0]
    n = len(frames)
    bbox = np.array([[100.0 * f + i, 150, 100.0 * f + i + 50, 220] for i, f in enumerate(frames)])
    dims = np.array([[1.6, 1.8, 4.2] if t == "Car" else [1.7, 0.6, 1.8] for t in types])
    return KittiObjects(
        frame=np.array(frames),
        track_id=np.full(n, -1),
        obj_type=np.array(types, dtype="<U16"),
        truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64),
        alpha=np.zeros(n),
        bbox=bbox,
        dimensions=dims,
        location=np.c_[np.zeros(n), np.full(n, 1.6), z],
        rotation_y=np.full(n, -np.pi / 2),
        score=np.array([5.0, 4.0, 5.0, 5.0, 5.0]),
    )


def test_detection_boxes_are_written_and_kept_while_predicted():
    dets = _detections()
    tracker = Tracker(load_config("ab3dmot"))
    rows = track_sequence(tracker, dets, 5, CALIB, box2d="detection")
    car = rows.obj_type == "Car"
    by_frame = {int(f): b for f, b in zip(rows.frame[car], rows.bbox[car], strict=True)}
    assert sorted(by_frame) == [0, 1, 2, 3, 4]  # frame 3: predicted (punish_num 1)
    for f, det_row in ((0, 0), (1, 2), (2, 3), (3, 3), (4, 4)):
        np.testing.assert_array_equal(by_frame[f], dets.bbox[det_row])  # 3: stale, as AB3DMOT
    cyclist = rows.bbox[rows.obj_type == "Cyclist"]
    np.testing.assert_array_equal(cyclist[0], dets.bbox[1])
    projected = track_sequence(tracker, dets, 5, CALIB)
    np.testing.assert_array_equal(projected.location, rows.location)
    assert not np.allclose(projected.bbox, rows.bbox)
    with pytest.raises(ValueError, match="box2d"):
        track_sequence(tracker, dets, 5, CALIB, box2d="stale")
