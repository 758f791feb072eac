"""KITTI 3D MOT evaluation (AB3DMOT protocol): geometry, counting rules, golden figures."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shared_data import KITTI, needs_kitti

from easypoly.datasets.kitti import KittiObjects
from easypoly.eval.kitti.iou import bev_intersection, iou_3d_camera
from easypoly.eval.kitti.mot import evaluate_class, evaluate_kitti, recall_thresholds


def _quad(x, z, l, w, ry):
    c, s = np.cos(ry), np.sin(ry)
    pts = np.array([[0.5, 0.5], [0.5, -0.5], [-0.5, -0.5], [-0.5, 0.5]]) * [l, w]
    return np.stack([c * pts[:, 0] + s * pts[:, 1] + x, -s * pts[:, 0] + c * pts[:, 1] + z], 1)


box = st.tuples(
    st.floats(-3, 3), st.floats(-3, 3), st.floats(0.3, 5), st.floats(0.3, 5), st.floats(-4, 4)
)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(box, box), min_size=1, max_size=8))
def test_bev_intersection_matches_shapely(pairs):
    from shapely.geometry import Polygon

    a = np.array([_quad(*p[0]) for p in pairs])
    b = np.array([_quad(*p[1]) for p in pairs])
    ours = bev_intersection(a, b)
    ref = [Polygon(pa).intersection(Polygon(pb)).area for pa, pb in zip(a, b, strict=True)]
    np.testing.assert_allclose(ours, ref, atol=1e-9, rtol=1e-9)


@settings(max_examples=100, deadline=None)
@given(box, box)
def test_iou_3d_symmetric_bounded_and_self_one(p, q):
    def cam(t, y, h):
        x, z, l, w, ry = t
        return np.array([[x, y, z]]), np.array([[h, w, l]]), np.array([ry])

    a, b = cam(p, 1.6, 1.5), cam(q, 1.2, 1.8)
    ab, ba = iou_3d_camera(*a, *b), iou_3d_camera(*b, *a)
    np.testing.assert_allclose(ab, ba, atol=1e-12)
    assert 0.0 <= ab[0] <= 1.0 + 1e-12
    np.testing.assert_allclose(iou_3d_camera(*a, *a), [1.0], atol=1e-9)


def test_iou_3d_vertical_overlap():
    loc, dim, ry = np.array([[0.0, 2.0, 10.0]]), np.array([[2.0, 2.0, 4.0]]), np.array([0.0])
    up = loc - [[0.0, 1.0, 0.0]]  # lifted by half its height: half the volume shared
    np.testing.assert_allclose(iou_3d_camera(loc, dim, ry, up, dim, ry), [1 / 3])


def _objects(rows):
    """rows: (frame, id, type, x, z, score, trunc, occ, bbox) with a 1.5 x 1.6 x 4 m box."""
    n = len(rows)
    return KittiObjects(
        frame=np.array([r[0] for r in rows], dtype=np.int64),
        track_id=np.array([r[1] for r in rows], dtype=np.int64),
        obj_type=np.array([r[2] for r in rows]),
        truncated=np.array([r[6] for r in rows], dtype=float),
        occluded=np.array([r[7] for r in rows], dtype=np.int64),
        alpha=np.zeros(n),
        bbox=np.array([r[8] for r in rows], dtype=float).reshape(n, 4),
        dimensions=np.tile([1.5, 1.6, 4.0], (n, 1)),
        location=np.array([[r[3], 1.6, r[4]] for r in rows], dtype=float).reshape(n, 3),
        rotation_y=np.zeros(n),
        score=np.array([r[5] for r in rows], dtype=float),
    )


BIG = (100.0, 100.0, 200.0, 200.0)


def _gt(frame, tid, x, z, typ="Car", trunc=0, occ=0, bbox=BIG):
    return (frame, tid, typ, x, z, np.nan, trunc, occ, bbox)


def _tr(frame, tid, x, z, score=1.0, typ="Car", bbox=BIG):
    return (frame, tid, typ, x, z, score, 0, 0, bbox)


def _eval(gt_rows, tr_rows, n_frames, cls="car"):
    gt = _objects(gt_rows)
    tr = _objects(tr_rows) if tr_rows else KittiObjects.empty()
    return evaluate_class({"s": gt}, {"s": tr}, [("s", n_frames)], cls)


def test_perfect_tracks():
    n = 50  # enough boxes for all 40 recall levels
    gt = [_gt(f, 1, 0.0, 10.0 + f) for f in range(n)] + [_gt(f, 2, 5.0, 20.0) for f in range(n)]
    tr = [_tr(f, 7, 0.0, 10.0 + f) for f in range(n)] + [_tr(f, 8, 5.0, 20.0) for f in range(n)]
    res = _eval(gt, tr, n)
    assert res["sAMOTA"] == pytest.approx(1.0)
    assert res["AMOTA"] == pytest.approx(1.0)
    assert res["AMOTP"] == pytest.approx(1.0)
    assert res["MOTA"] == pytest.approx(1.0)
    assert (res["IDS"], res["FRAG"], res["FP"], res["FN"]) == (0, 0, 0, 0)
    assert res["MOTP"] == pytest.approx(1.0)


def test_few_boxes_reach_few_recall_levels():
    # 10 boxes: at most one threshold per box, the first (recall 0) dropped -> 9 of 40 levels
    gt = [_gt(f, 1, 0.0, 10.0) for f in range(10)]
    tr = [_tr(f, 7, 0.0, 10.0) for f in range(10)]
    assert _eval(gt, tr, 10)["sAMOTA"] == pytest.approx(9 / 40)


def test_id_switch_and_fragment():
    gt = [_gt(f, 1, 0.0, 10.0) for f in range(6)]
    tr = [_tr(f, 7, 0.0, 10.0) for f in (0, 1)] + [_tr(f, 8, 0.0, 10.0) for f in (2, 3)]
    tr += [_tr(5, 8, 0.0, 10.0)]  # frame 4 missed, then resumed
    res = _eval(gt, tr, 6)
    assert res["IDS"] == 1
    assert res["FRAG"] == 2  # the switch at frame 2 and the resumption at frame 5
    assert res["FN"] == 1 and res["FP"] == 0


def test_ignore_rules():
    gt = [
        _gt(0, 1, 0.0, 10.0),
        _gt(0, 2, 6.0, 10.0, typ="Van"),  # neighbouring class: matched -> ignored TP
        _gt(0, 3, -6.0, 10.0, trunc=1),  # truncated: unmatched -> ignored FN
        _gt(0, 4, 12.0, 30.0, occ=3),
        (0, -1, "DontCare", -1000.0, -1000.0, np.nan, -1, -1, (500.0, 0.0, 700.0, 300.0)),
    ]
    tr = [
        _tr(0, 10, 0.0, 10.0),
        _tr(0, 11, 6.0, 10.0),
        _tr(0, 12, 30.0, 40.0, bbox=(0.0, 0.0, 50.0, 20.0)),  # 20 px tall, unmatched: ignored
        _tr(0, 13, -30.0, 40.0, bbox=(550.0, 10.0, 650.0, 100.0)),  # inside DontCare: ignored
        _tr(0, 14, 40.0, 40.0),  # a real false positive
    ]
    res = _eval(gt, tr, 1)
    assert res["n_gt"] == 1
    assert (res["FP"], res["FN"], res["TP"]) == (1, 0, 2)  # TP counts the ignored one too
    assert res["MOTA"] == pytest.approx(0.0)


def test_pedestrian_protocol_never_loads_person():
    gt = [_gt(0, 1, 0.0, 10.0, typ="Pedestrian"), _gt(0, 2, 5.0, 10.0, typ="Person")]
    tr = [_tr(0, 1, 0.0, 10.0, typ="Pedestrian"), _tr(0, 2, 5.0, 10.0, typ="Pedestrian")]
    res = _eval(gt, tr, 1, "pedestrian")
    assert (res["TP"], res["FP"], res["FN"]) == (1, 1, 0)


def test_low_scored_track_removed_by_threshold():
    gt = [_gt(f, 1, 0.0, 10.0) for f in range(4)]
    tr = [_tr(f, 1, 0.0, 10.0, score=0.9) for f in range(4)] + [
        _tr(f, 2, 20.0, 30.0, score=0.1) for f in range(4)
    ]
    res = _eval(gt, tr, 4)
    assert res["MOTA"] == pytest.approx(1.0)  # at the best threshold the clutter track is gone
    assert res["score_threshold"] == pytest.approx(0.9)


def test_recall_thresholds():
    scores = np.arange(1, 81)[::-1] / 80.0
    th, rec = recall_thresholds(scores, 80)
    assert len(th) == 40
    np.testing.assert_allclose(rec, np.arange(1, 41) / 40, atol=1e-12)
    np.testing.assert_allclose(th[:3], [79 / 80, 77 / 80, 75 / 80])
    th, rec = recall_thresholds(scores[:40], 80)  # recall only reaches 0.5
    assert len(th) == 20


@needs_kitti
def test_golden_reference_tracker_figures():
    """Regression of this evaluator on the reference tracker's val output (Car)."""
    res = evaluate_kitti(
        KITTI / "label_02",
        KITTI / "reference" / "third_party_sha_key",
        KITTI / "splits" / "val.seqmap",
        classes=("car",),
    )["car"]
    assert round(100 * res["sAMOTA"], 2) == pytest.approx(96.04)
    assert round(100 * res["MOTA"], 2) == pytest.approx(88.51)
    assert (res["IDS"], res["FP"], res["FN"], res["n_gt"]) == (5, 524, 434, 8379)


def _drifting_pair(n=50):
    """Two perfect car tracks; track 7's scores alternate 0.7 / 0.9, whose mean
    (0.7999999999999997) re-averages to a smaller value, below its own score threshold."""
    gt = [_gt(f, 1, 0.0, 10.0 + f) for f in range(n)] + [_gt(f, 2, 5.0, 20.0) for f in range(n)]
    tr = [_tr(f, 7, 0.0, 10.0 + f, score=0.7 if f % 2 else 0.9) for f in range(n)]
    tr += [_tr(f, 8, 5.0, 20.0, score=0.95) for f in range(n)]
    return _objects(gt), _objects(tr)


def test_reaveraging_drift_drops_the_threshold_track():
    gt, tr = _drifting_pair()
    args = ({"s": gt}, {"s": tr}, [("s", 50)], "car")
    faithful = evaluate_class(*args)
    exact = evaluate_class(*args, exact_means=True)
    # the reference loses track 7 at every recall level above 1/2 (its own threshold)
    assert exact["sAMOTA"] == pytest.approx(1.0)
    assert faithful["sAMOTA"] < 0.9
    # every sampled threshold is re-evaluated with re-averaged means, the best-MOTA one too
    assert (faithful["MOTA"], faithful["FN"]) == (pytest.approx(0.5), 50)
    assert (exact["MOTA"], exact["FN"]) == (pytest.approx(1.0), 0)


def test_track_level_scores_are_immune_to_the_drift():
    from easypoly.datasets.kitti.run import track_level_scores

    gt, tr = _drifting_pair()
    tr = track_level_scores(tr)
    args = ({"s": gt}, {"s": tr}, [("s", 50)], "car")
    assert evaluate_class(*args)["sAMOTA"] == evaluate_class(*args, exact_means=True)["sAMOTA"]
    assert evaluate_class(*args)["sAMOTA"] == pytest.approx(1.0)
