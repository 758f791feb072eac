"""KITTI readers / writer, calibration, camera <-> ground-plane conversion and projection."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shared_data import KITTI, needs_kitti

from easypoly.boxes import Boxes
from easypoly.classes import class_id
from easypoly.datasets.kitti import (
    DETECTION_TYPE_NAMES,
    KittiObjects,
    camera_corners,
    camera_to_ground,
    ground_to_camera,
    objects_to_boxes,
    observation_angle,
    project_to_image,
    read_calib,
    read_detection_dir,
    read_detections,
    read_labels,
    read_results,
    read_seqmap,
    sigmoid,
    write_results,
)
from easypoly.datasets.kitti.detection_files import read_detection_split
from easypoly.datasets.kitti.files import wrap_kitti_angle
from easypoly.errors import InputError

LABELS = """\
0 -1 DontCare -1 -1 -10.000000 356.40 195.81 374.10 216.65 -1000 -1000 -1000 -10 -1 -1 -1
0 0 Car 0 0 -1.79 786.7 180.1 1241.0 374.0 1.52 1.68 4.45 2.93 1.61 6.43 -1.58
1 0 Car 1 2 -1.79 786.7 180.1 1241.0 374.0 1.52 1.68 4.45 2.93 1.61 6.43 -1.58
"""
DETECTIONS = """\
0,2,786.7492,180.1760,1241.0000,374.0000,12.2286,1.5206,1.6824,4.4501,2.9312,1.6089,6.4281,-1.5828,-2.0107
3,1,100.0,150.0,120.0,200.0,-0.5,1.7,0.6,0.8,-5.0,1.6,20.0,0.3,0.55
"""
CALIB = """\
P0: 7.2e+02 0 6.0e+02 0 0 7.2e+02 1.7e+02 0 0 0 1 0
P2: 7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.72854e+02 2.16e-01 0 0 1 2.7e-03
R0_rect: 1 0 0 0 1 0 0 0 1
Tr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0
"""


def test_read_labels_fields(tmp_path):
    path = tmp_path / "0000.txt"
    path.write_text(LABELS)
    lab = read_labels(path)
    assert len(lab) == 3
    assert list(lab.obj_type) == ["DontCare", "Car", "Car"]
    assert lab.track_id.tolist() == [-1, 0, 0]
    assert lab.occluded.tolist() == [-1, 0, 2]
    np.testing.assert_allclose(lab.dimensions[1], [1.52, 1.68, 4.45])
    np.testing.assert_allclose(lab.location[1], [2.93, 1.61, 6.43])
    assert np.isnan(lab.score).all()


def test_read_errors_name_file_and_row(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text(LABELS + "2 1 Car 0 0 1 2 3\n")
    with pytest.raises(InputError, match=r"bad.txt: row 4: expected 17"):
        read_labels(path)
    path.write_text("0,2,1,2,3,4,x,1,1,1,1,1,1,1,1\n")
    with pytest.raises(InputError, match="bad.txt"):
        read_detections(path)
    path.write_text("0,7,1,2,3,4,1,1,1,1,1,1,1,1,1\n")
    with pytest.raises(InputError, match="unknown type id 7"):
        read_detections(path)
    with pytest.raises(InputError, match="missing.txt"):
        read_labels(tmp_path / "missing.txt")


def test_read_detections_sigmoid_keeps_ranking(tmp_path):
    path = tmp_path / "0000.txt"
    path.write_text(DETECTIONS)
    raw = read_detections(path, score="raw")
    prob = read_detections(path)
    assert list(prob.obj_type) == ["Car", "Pedestrian"]
    np.testing.assert_allclose(raw.score, [12.2286, -0.5])
    np.testing.assert_allclose(prob.score, 1 / (1 + np.exp(-raw.score)))
    assert np.all((prob.score > 0) & (prob.score < 1))
    assert np.argsort(prob.score).tolist() == np.argsort(raw.score).tolist()
    assert prob.track_id.tolist() == [-1, -1]


@given(st.lists(st.floats(-50, 50), min_size=2, max_size=20))
def test_sigmoid_monotone_and_bounded(x):
    s = sigmoid(np.array(x))
    assert np.all((s >= 0) & (s <= 1))
    order = np.argsort(x, kind="stable")
    assert np.all(np.diff(s[order]) >= 0)


def test_read_detection_dir(tmp_path):
    (tmp_path / "Car").mkdir()
    (tmp_path / "Cyclist").mkdir()
    (tmp_path / "Car" / "0001.txt").write_text(DETECTIONS.splitlines()[0] + "\n")
    (tmp_path / "Cyclist" / "0001.txt").write_text("")
    det = read_detection_dir(tmp_path, "0001")
    assert len(det) == 1 and det.obj_type[0] == "Car"
    # a sequence without any file is a wrong folder or seqmap, not a sequence without boxes
    with pytest.raises(InputError, match=r"no detection file for sequence 0002 in Car, Ped"):
        read_detection_dir(tmp_path, "0002")
    (tmp_path / "Car" / "0002.txt").write_text("")
    assert len(read_detection_dir(tmp_path, "0002")) == 0
    with pytest.raises(InputError, match="sub-folders"):
        read_detection_dir(tmp_path / "Car", "0001")


def _detection_rows(scores, rotation_y=0.3, alpha=0.55, kitti_type="Pedestrian") -> str:
    """CSV rows of one type, one per score (frame = row index)."""
    type_id = {name: i for i, name in DETECTION_TYPE_NAMES.items()}[kitti_type]
    return "".join(
        f"{f},{type_id},100.0,150.0,120.0,200.0,{s!r},1.7,0.6,0.8,-5.0,1.6,20.0,"
        f"{rotation_y!r},{alpha!r}\n"
        for f, s in enumerate(scores)
    )


def _write_sequences(root, sequences: dict[str, dict[str, list[float]]]) -> None:
    """``root/<Type>/<seq>.txt`` with the given scores per sequence and type."""
    for seq, by_type in sequences.items():
        for kitti_type, scores in by_type.items():
            (root / kitti_type).mkdir(parents=True, exist_ok=True)
            rows = _detection_rows(scores, kitti_type=kitti_type)
            (root / kitti_type / f"{seq}.txt").write_text(rows)


def test_score_auto_detects_logits_and_probabilities(tmp_path):
    logits = [12.2, -0.5, 3.0]
    probabilities = [float(p) for p in sigmoid(np.array(logits))]
    _write_sequences(tmp_path / "logit", {"0000": {"Car": logits}})
    _write_sequences(tmp_path / "prob", {"0000": {"Car": probabilities}})
    from_logits, scale = read_detection_split(tmp_path / "logit", ["0000"])
    from_probs, prob_scale = read_detection_split(tmp_path / "prob", ["0000"])
    np.testing.assert_array_equal(from_logits["0000"].score, probabilities)
    np.testing.assert_array_equal(from_probs["0000"].score, probabilities)
    assert (scale.scale, scale.requested, scale.count) == ("logit", "auto", 3)
    assert (scale.low, scale.high) == (-0.5, 12.2)
    assert scale.describe() == "logits (sigmoid applied; detected), range -0.5..12.2"
    assert prob_scale.scale == "probability"
    assert prob_scale.describe().startswith("probabilities (kept; detected), range 0.3775..")
    # the single-file and single-sequence readers decide the same way
    np.testing.assert_array_equal(
        read_detections(tmp_path / "prob/Car/0000.txt").score, probabilities
    )
    np.testing.assert_array_equal(
        read_detection_dir(tmp_path / "logit", "0000").score, probabilities
    )
    (tmp_path / "prob" / "Car" / "0009.txt").write_text("")
    assert read_detection_split(tmp_path / "prob", ["0009"])[1].describe().endswith("no detections")


def test_score_scale_decided_once_per_run(tmp_path):
    """A file whose logits all happen to lie in [0, 1] is still read as logits in its run."""
    _write_sequences(
        tmp_path,
        {"0000": {"Car": [5.0, -0.3], "Cyclist": [0.2, 0.9]}, "0001": {"Pedestrian": [0.4, 0.6]}},
    )
    out, scale = read_detection_split(tmp_path, ["0000", "0001"])
    assert scale.scale == "logit" and scale.count == 6
    np.testing.assert_array_equal(out["0001"].score, sigmoid(np.array([0.4, 0.6])))
    cyclist = out["0000"].take(out["0000"].obj_type == "Cyclist")
    np.testing.assert_array_equal(cyclist.score, sigmoid(np.array([0.2, 0.9])))
    # alone, sequence 0001 looks like probabilities: force the scale the run found
    np.testing.assert_array_equal(read_detection_dir(tmp_path, "0001").score, [0.4, 0.6])
    with pytest.warns(UserWarning, match="range 0.4..0.6"):  # (forced on scores in [0, 1])
        again = read_detection_dir(tmp_path, "0001", score=scale.scale)
    np.testing.assert_array_equal(again.score, out["0001"].score)


def test_forced_score_scales(tmp_path):
    _write_sequences(tmp_path, {"0000": {"Car": [0.1, 0.8]}, "0001": {"Car": [0.5, 1.5, -2.0]}})
    with pytest.warns(UserWarning, match=r"all lie in \[0, 1\] \(range 0.1..0.8, 2 boxes\)") as rec:
        forced, scale = read_detection_split(tmp_path, ["0000"], score="sigmoid")
    assert str(tmp_path) in str(rec[0].message)
    np.testing.assert_array_equal(forced["0000"].score, sigmoid(np.array([0.1, 0.8])))
    assert scale.describe() == "logits (sigmoid applied; forced), range 0.1..0.8"
    assert read_detection_split(tmp_path, ["0000"], score="probability")[1].scale == "probability"
    with pytest.raises(
        InputError, match=r"Car/0001.txt: data row 2: score 1.5 is outside \[0, 1\]"
    ):
        read_detection_split(tmp_path, ["0000", "0001"], score="probability")
    with pytest.raises(InputError, match=r"0001.txt: data row 2: score 1.5"):
        read_detections(tmp_path / "Car" / "0001.txt", score="probability")
    raw, raw_scale = read_detection_split(tmp_path, ["0001"], score="raw")
    np.testing.assert_array_equal(raw["0001"].score, [0.5, 1.5, -2.0])
    assert raw_scale.describe() == "raw values (no transform; forced), range -2..1.5"
    logit, logit_scale = read_detection_split(tmp_path, ["0001"], score="logit")
    assert logit_scale.requested == "sigmoid"
    np.testing.assert_array_equal(logit["0001"].score, sigmoid(np.array([0.5, 1.5, -2.0])))
    with pytest.raises(ValueError, match="score must be one of"):
        read_detections(tmp_path / "Car" / "0001.txt", score="softmax")


def test_angles_wrapped_into_minus_pi_pi(tmp_path):
    path = tmp_path / "0000.txt"
    path.write_text(
        _detection_rows([2.0], rotation_y=3.9022, alpha=-4.5402)
        + _detection_rows([2.0], rotation_y=-np.pi, alpha=np.pi)
        + _detection_rows([2.0], rotation_y=0.1, alpha=-10.0)
    )
    det = read_detections(path)
    np.testing.assert_allclose(det.rotation_y[:2], [3.9022 - 2 * np.pi, np.pi], atol=1e-12)
    np.testing.assert_allclose(det.alpha[:2], [-4.5402 + 2 * np.pi, np.pi], atol=1e-12)
    assert det.rotation_y[2] == 0.1  # in range: unchanged, bit for bit
    assert det.alpha[2] == -10.0  # KITTI's "no observation angle"
    labels = tmp_path / "labels.txt"
    labels.write_text(LABELS + "2 1 Car 0 0 4.0 1 2 3 4 1.5 1.6 4 0 1.6 9 -3.5\n")
    lab = read_labels(labels)
    assert (lab.alpha[0], lab.rotation_y[0]) == (-10.0, -1.0)  # DontCare kept as written
    np.testing.assert_allclose(lab.alpha[3], 4.0 - 2 * np.pi)
    np.testing.assert_allclose(lab.rotation_y[3], -3.5 + 2 * np.pi)


@given(st.floats(-50, 50, allow_nan=False))
def test_wrap_kitti_angle_interval(a):
    w = float(wrap_kitti_angle(a))
    assert -np.pi < w <= np.pi
    assert _angle_diff(w, a) < 1e-12
    if -np.pi < a <= np.pi:
        assert w == a


def test_results_writer_angles_read_back_in_range(tmp_path):
    """The writer's angles (tracker output, [-pi, pi)) read back in (-pi, pi], same headings."""
    ry = np.array([-np.pi, -3.0, 0.0, 3.1415926, 3.0])
    n = len(ry)
    location = np.tile([1.0, 1.6, 10.0], (n, 1))
    obj = _result_rows(np.arange(n), np.arange(n), ["Car"] * n, np.full(n, 0.5))
    obj = replace(obj, location=location, rotation_y=ry, alpha=observation_angle(location, ry))
    back = read_results(write_results(tmp_path / "0000.txt", obj))
    for got, want in ((back.rotation_y, ry), (back.alpha, obj.alpha)):
        assert np.all((got > -np.pi) & (got <= np.pi))
        assert _angle_diff(got, want).max() < 1e-6


def test_results_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    n = 7
    obj = KittiObjects(
        frame=np.array([3, 0, 1, 1, 2, 0, 5]),
        track_id=np.arange(n),
        obj_type=np.array(["Car", "Pedestrian", "Cyclist", "Car", "Car", "Car", "Pedestrian"]),
        truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64),
        alpha=rng.uniform(-3, 3, n),
        bbox=rng.uniform(0, 300, (n, 4)),
        dimensions=rng.uniform(0.5, 5, (n, 3)),
        location=rng.uniform(-20, 40, (n, 3)),
        rotation_y=rng.uniform(-3, 3, n),
        score=rng.uniform(0, 1, n),
    )
    path = write_results(tmp_path / "out" / "0000.txt", obj)
    back = read_results(path)
    order = np.argsort(obj.frame, kind="stable")
    assert back.frame.tolist() == obj.frame[order].tolist()
    assert back.track_id.tolist() == obj.track_id[order].tolist()
    assert list(back.obj_type) == list(obj.obj_type[order])
    np.testing.assert_allclose(back.location, obj.location[order], atol=1e-6)
    np.testing.assert_allclose(back.bbox, obj.bbox[order], atol=1e-4)
    np.testing.assert_allclose(back.score, obj.score[order], atol=1e-6)
    assert not list(path.parent.glob(".*tmp"))
    dup = KittiObjects.concat([obj.take([0]), obj.take([0])])
    with pytest.raises(InputError, match="repeats"):
        write_results(tmp_path / "dup.txt", dup)
    empty = write_results(tmp_path / "empty.txt", KittiObjects.empty())
    assert len(read_results(empty)) == 0


def test_seqmap(tmp_path):
    path = tmp_path / "val.seqmap"
    path.write_text("0001 empty 000000 000447\n6 empty 000000 000270")
    assert read_seqmap(path) == [("0001", 447), ("0006", 270)]
    path.write_text("0001 empty\n")
    with pytest.raises(InputError, match="row 1"):
        read_seqmap(path)


def test_calib(tmp_path):
    path = tmp_path / "0000.txt"
    path.write_text(CALIB)
    cal = read_calib(path)
    assert cal.P2.shape == (3, 4) and cal.R0_rect.shape == (3, 3)
    np.testing.assert_allclose(cal.velo_to_rect([[10.0, 1.0, 0.5]]), [[-1.0, -0.5, 10.0]])
    path.write_text(CALIB.replace("R0_rect", "R_rect").replace("Tr_velo_to_cam", "Tr_velo_cam"))
    assert read_calib(path).R0_rect.shape == (3, 3)
    path.write_text("P2: 1 2 3\n")
    with pytest.raises(InputError, match="P2"):
        read_calib(path)


finite = st.floats(-80, 80, allow_nan=False)
positive = st.floats(0.2, 12, allow_nan=False)
angle = st.floats(-np.pi, np.pi, allow_nan=False, exclude_max=True)


def _angle_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


@given(finite, finite, finite, positive, positive, positive, angle)
def test_camera_ground_round_trip(x, y, z, h, w, l, ry):
    loc, dim, r = np.array([[x, y, z]]), np.array([[h, w, l]]), np.array([ry])
    center, size, yaw = camera_to_ground(loc, dim, r)
    loc2, dim2, r2 = ground_to_camera(center, size, yaw)
    np.testing.assert_allclose(loc2, loc, atol=1e-9)
    np.testing.assert_allclose(dim2, dim)
    assert _angle_diff(r2, r).max() < 1e-12
    # and the other way round
    c3, s3, y3 = camera_to_ground(*ground_to_camera(center, size, yaw))
    np.testing.assert_allclose(c3, center, atol=1e-9)
    np.testing.assert_allclose(s3, size)
    assert _angle_diff(y3, yaw).max() < 1e-12


@given(finite, finite, finite, positive, positive, positive, angle)
def test_ground_frame_is_the_same_box(x, y, z, h, w, l, ry):
    """Corners agree: the camera box and its ground-plane Boxes occupy the same space."""
    loc, dim, r = np.array([[x, y, z]]), np.array([[h, w, l]]), np.array([ry])
    center, size, yaw = camera_to_ground(loc, dim, r)
    cam = camera_corners(loc, dim, r)[0]  # (8, 3) camera frame
    ground = np.stack([cam[:, 2], -cam[:, 0], -cam[:, 1]], 1)  # same points, ground axes
    bev = Boxes.from_arrays(center, size, yaw).corners_bev()[0]
    np.testing.assert_allclose(np.sort(ground[:4, :2], 0), np.sort(bev, 0), atol=1e-9)
    assert np.isclose(ground[:, 2].min(), center[0, 2] - h / 2)
    assert np.isclose(ground[:, 2].max(), center[0, 2] + h / 2)
    heading = cam[0] + cam[1] - cam[2] - cam[3]  # rear -> front, camera frame
    assert _angle_diff(np.arctan2(-heading[0], heading[2]), yaw[0]) < 1e-9


def test_known_headings():
    # ry = -pi/2: the object faces camera z (forward) -> ground yaw 0; ry = 0 faces camera x
    # (right) -> yaw -pi/2.
    _, _, yaw = camera_to_ground(np.zeros((2, 3)), np.ones((2, 3)), np.array([-np.pi / 2, 0.0]))
    np.testing.assert_allclose(yaw, [0.0, -np.pi / 2], atol=1e-12)
    center, _, _ = camera_to_ground(
        np.array([[1.0, 1.7, 10.0]]), np.array([[1.5, 1.6, 4.0]]), [0.0]
    )
    np.testing.assert_allclose(center, [[10.0, -1.0, 0.75 - 1.7]])


def test_objects_to_boxes_drops_untracked_types(tmp_path):
    path = tmp_path / "0000.txt"
    path.write_text(LABELS + "1 3 Van 0 0 1 1 1 2 2 1.5 1.6 4 0 1.6 9 0\n")
    boxes = objects_to_boxes(read_labels(path))
    assert len(boxes) == 2
    assert boxes.label.tolist() == [class_id("car")] * 2
    np.testing.assert_allclose(boxes.score, 1.0)


def test_observation_angle():
    alpha = observation_angle(np.array([[0.0, 1.0, 10.0], [10.0, 1.0, 0.0]]), np.array([0.5, 0.5]))
    np.testing.assert_allclose(alpha, [0.5, 0.5 - np.pi / 2])


P2 = np.array([[721.5, 0, 609.6, 44.9], [0, 721.5, 172.9, 0.2], [0, 0, 1, 0.003]])


def test_projection_in_front_matches_corners():
    loc, dim, ry = np.array([[1.0, 1.6, 15.0]]), np.array([[1.5, 1.6, 4.0]]), np.array([0.3])
    box, visible = project_to_image(loc, dim, ry, P2)
    corners = camera_corners(loc, dim, ry)[0]
    uvw = corners @ P2[:, :3].T + P2[:, 3]
    uv = uvw[:, :2] / uvw[:, 2:]
    assert visible[0]
    np.testing.assert_allclose(box[0], [*uv.min(0), *uv.max(0)], atol=1e-9)


def test_projection_partly_and_wholly_behind():
    loc = np.array([[2.0, 1.6, 1.0], [0.0, 1.6, -10.0], [200.0, 1.6, 10.0]])
    dim = np.array([[1.5, 1.6, 6.0]] * 3)
    ry = np.array([-np.pi / 2] * 3)  # length along z: the first box straddles the camera
    box, visible = project_to_image(loc, dim, ry, P2, image_size=(1242, 375))
    assert visible.tolist() == [True, False, False]
    assert np.all(np.isfinite(box))
    assert 0 <= box[0, 0] <= box[0, 2] <= 1241 and 0 <= box[0, 1] <= box[0, 3] <= 374
    assert box[0, 2] == 1241  # the visible part reaches the right image border
    np.testing.assert_array_equal(box[1:], 0.0)


@settings(max_examples=50, deadline=None)
@given(finite, st.floats(0.5, 60), angle, positive)
def test_projection_clipped_to_image(x, z, ry, l):
    box, visible = project_to_image(np.array([[x, 1.6, z]]), np.array([[1.5, 1.7, l]]), [ry], P2)
    assert np.all(box[:, [0, 2]] >= 0) and np.all(box[:, [0, 2]] <= 1241)
    assert np.all(box[:, [1, 3]] >= 0) and np.all(box[:, [1, 3]] <= 374)
    assert np.all(box[:, 2] >= box[:, 0]) and np.all(box[:, 3] >= box[:, 1])


@needs_kitti
def test_projection_reproduces_pointrcnn_2d_boxes():
    det = read_detections(KITTI / "detections" / "pointrcnn" / "Car" / "0001.txt")
    cal = read_calib(KITTI / "calib" / "0001.txt")
    box, visible = project_to_image(det.location, det.dimensions, det.rotation_y, cal.P2)
    assert visible.all()
    assert np.abs(box - det.bbox).max() < 0.1  # pixels
    assert _angle_diff(observation_angle(det.location, det.rotation_y), det.alpha).max() < 1e-3


def _result_rows(frame, track_id, obj_type, score) -> KittiObjects:
    """Result rows with the given frames, ids, types and scores (boxes irrelevant)."""
    n = len(score)
    return KittiObjects(
        frame=np.asarray(frame),
        track_id=np.asarray(track_id),
        obj_type=np.array(obj_type, dtype="<U16"),
        truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64),
        alpha=np.zeros(n),
        bbox=np.zeros((n, 4)),
        dimensions=np.ones((n, 3)),
        location=np.ones((n, 3)),
        rotation_y=np.zeros(n),
        score=np.asarray(score, dtype=float),
    )


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 5), st.floats(0.0, 1.0), st.sampled_from(["Car", "Cyclist"])),
        min_size=1,
        max_size=300,
    )
)
def test_track_level_scores_exact_track_means(rows):
    from easypoly.datasets.kitti.run import TRACK_SCORE_STEP, track_level_scores

    objects = _result_rows(
        np.arange(len(rows)), [r[0] for r in rows], [r[2] for r in rows], [r[1] for r in rows]
    )
    out = track_level_scores(objects)
    for key in {(r[2], r[0]) for r in rows}:
        sel = (objects.obj_type == key[0]) & (objects.track_id == key[1])
        values = out.score[sel]
        assert np.all(values == values[0])  # one score per track (type and id)
        assert abs(values[0] - objects.score[sel].mean()) <= TRACK_SCORE_STEP
        # the reference's arithmetic: a Python sum of the copies over their count, repeated
        again = values[0]
        for _ in range(3):
            again = sum([again] * int(sel.sum())) / float(sel.sum())
        assert again == values[0]
    np.testing.assert_array_equal(out.frame, objects.frame)


def test_confident_tracks_keeps_whole_tracks_by_mean_score():
    from easypoly.datasets.kitti.run import confident_tracks

    objects = _result_rows(
        [0, 1, 2, 0, 1, 0],
        [1, 1, 1, 2, 2, 3],
        ["Car", "Car", "Car", "Car", "Car", "Pedestrian"],
        [0.9, 0.1, 0.8, 0.6, 0.5, 0.2],  # track means: 0.6, 0.55, 0.2
    )
    kept = confident_tracks(objects, {"Car": 0.58})
    np.testing.assert_array_equal(kept.track_id, [1, 1, 1, 3])  # a low frame does not cut a track
    assert len(confident_tracks(objects, {"Car": 0.0, "Pedestrian": 0.5}).frame) == 5
    assert len(confident_tracks(KittiObjects.empty(), {"Car": 0.5}).frame) == 0
