"""Class-wise greedy NMS and Scale-NMS: hand cases, an oracle, properties, backend parity."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.boxes import Boxes
from easypoly.classes import BUILTIN_CLASSES, class_id
from easypoly.errors import InputError
from easypoly.geometry import METRICS, pair_values
from easypoly.preprocess import NMS, nms

BACKENDS = ["numba", "numpy"]


def _boxes(rows, names=None, scores=None):
    rows = np.asarray(rows, dtype=float).reshape(-1, 7)
    n = len(rows)
    labels = [class_id(c) for c in (names or ["car"] * n)]
    return Boxes.from_arrays(
        rows[:, :3],
        rows[:, 3:6],
        rows[:, 6],
        score=np.linspace(1.0, 0.5, n) if scores is None else np.asarray(scores, float),
        label=np.array(labels),
    )


def _crowd(seed, n=120, spread=15.0):
    """Clusters of noisy duplicates, several classes."""
    rng = np.random.default_rng(seed)
    k = max(n // 4, 1)
    centres = rng.uniform(-spread, spread, (k, 2))
    cls = rng.integers(0, 4, k)
    idx = rng.integers(0, k, n)
    rows = np.empty((n, 7))
    rows[:, :2] = centres[idx] + rng.normal(0, 0.5, (n, 2))
    rows[:, 2] = rng.normal(0, 0.2, n)
    rows[:, 3:6] = np.array([1.5, 3.5, 1.6]) * rng.uniform(0.6, 1.4, (n, 3))
    rows[:, 6] = rng.uniform(-np.pi, np.pi, k)[idx] + rng.normal(0, 0.2, n)
    names = [BUILTIN_CLASSES[c] for c in cls[idx]]
    return _boxes(rows, names, rng.random(n))


def _oracle(boxes, metric, thr, scale=1.0, max_dist=5.0):
    """Textbook greedy NMS, one class at a time, one pair at a time."""
    b7 = boxes.box7()
    b7[:, 3:6] *= scale
    keep = []
    for cls in np.unique(boxes.label):
        members = np.flatnonzero(boxes.label == cls)
        order = members[np.argsort(-boxes.score[members], kind="stable")]
        alive = list(order)
        while alive:
            top, alive = alive[0], alive[1:]
            keep.append(top)
            rest = []
            for other in alive:
                d = np.hypot(*(b7[top, :2] - b7[other, :2]))
                v = pair_values(metric, b7, b7, [top], [other], backend="numpy")[0]
                conflict = v < thr if METRICS[metric].is_distance else v > thr
                if not (d <= max_dist and conflict):
                    rest.append(other)
            alive = rest
    return np.sort(np.array(keep, dtype=np.int64))


@pytest.mark.parametrize("backend", BACKENDS)
def test_hand_cases(backend):
    car = [0, 0, 0, 2, 4, 1.5, 0]
    boxes = _boxes(
        [
            car,
            [0.5, 0, 0, 2, 4, 1.5, 0],  # overlaps box 0 heavily: suppressed
            [0.5, 0, 0, 2, 4, 1.5, 0],  # same place but a truck: other class, kept
            [3.0, 0, 0, 2, 4, 1.5, 0],  # IoU with 0 = 1/7 > 0.08 but 1 is gone: vs 0 only
            [20, 0, 0, 2, 4, 1.5, 0],  # far: kept
        ],
        ["car", "car", "truck", "car", "car"],
        [0.9, 0.8, 0.7, 0.6, 0.5],
    )
    np.testing.assert_array_equal(NMS("iou_bev", 0.08).keep(boxes, backend), [0, 2, 4])
    np.testing.assert_array_equal(NMS("iou_bev", 0.2).keep(boxes, backend), [0, 2, 3, 4])
    kept = NMS("iou_bev", 0.08)(boxes)
    np.testing.assert_array_equal(kept.score, [0.9, 0.7, 0.5])
    np.testing.assert_array_equal(nms(boxes, "iou_bev", 0.08), [0, 2, 4])


@pytest.mark.parametrize("backend", BACKENDS)
def test_distance_metric_suppresses_close_pairs(backend):
    boxes = _boxes(
        [[0, 0, 0, 1, 1, 1, 0], [0.4, 0, 0, 1, 1, 1, 0], [2.0, 0, 0, 1, 1, 1, 0]],
        scores=[0.5, 0.9, 0.7],
    )
    # Close (< 1 m) pairs conflict; the inverted sense would keep 0 and 1 and drop 2.
    np.testing.assert_array_equal(NMS("d_center", 1.0).keep(boxes, backend), [1, 2])
    np.testing.assert_array_equal(NMS("d_eucl", 0.3).keep(boxes, backend), [0, 1, 2])


@pytest.mark.parametrize("backend", BACKENDS)
def test_scale_nms_enlarges_small_boxes(backend):
    ped = [[0, 0, 0, 0.6, 0.6, 1.7, 0], [0.65, 0, 0, 0.6, 0.6, 1.7, 0]]  # 5 cm apart
    boxes = _boxes(ped, ["pedestrian", "pedestrian"], [0.9, 0.8])
    np.testing.assert_array_equal(NMS("iou_bev", 0.08).keep(boxes, backend), [0, 1])
    scaled = NMS("iou_bev", 0.08, scale={"pedestrian": 1.5})
    np.testing.assert_array_equal(scaled.keep(boxes, backend), [0])
    np.testing.assert_array_equal(boxes.size[:, 0], [0.6, 0.6])  # input untouched


@pytest.mark.parametrize("backend", BACKENDS)
def test_centre_gate_never_compares_far_pairs(backend):
    big = [[0, 0, 0, 3, 16, 4, 0], [6, 0, 0, 3, 16, 4, 0]]  # IoU 10/22, centres 6 m apart
    boxes = _boxes(big, ["bus", "bus"])
    np.testing.assert_array_equal(NMS("iou_bev", 0.08).keep(boxes, backend), [0, 1])
    np.testing.assert_array_equal(NMS("iou_bev", 0.08, max_dist=None).keep(boxes, backend), [0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_per_class_settings(backend):
    rows = [[0, 0, 0, 2, 4, 1.5, 0], [1.0, 0, 0, 2, 4, 1.5, 0]]  # IoU 0.6
    boxes = Boxes.concat(
        [_boxes(rows, ["car"] * 2), _boxes(rows, ["truck"] * 2), _boxes(rows, ["bus"] * 2)]
    )
    sup = NMS({"car": "iou_bev", "truck": "a_giou_bev"}, {"car": 0.7, "truck": 0.5, "bus": 0.1})
    # car: IoU 0.6 < 0.7 kept; truck: a_giou 0.6 > 0.5 suppressed; bus: no metric, untouched.
    np.testing.assert_array_equal(sup.keep(boxes, backend), [0, 1, 2, 4, 5])
    only_car = NMS("iou_bev", {"car": 0.5})
    np.testing.assert_array_equal(only_car.keep(boxes, backend), [0, 2, 3, 4, 5])


def test_bad_settings():
    with pytest.raises(InputError, match="unknown class name"):
        NMS("iou_bev", {"pedestrain": 0.1})
    with pytest.raises(InputError, match="unknown similarity metric"):
        NMS({"car": "iou2d"}, 0.1)
    with pytest.raises(ValueError, match="scale factors"):
        NMS("iou_bev", 0.1, scale={"car": 0.0})
    with pytest.raises(ValueError, match="backend"):
        NMS().keep(Boxes.empty(), backend="gpu")


def test_custom_metric_runs_on_the_numpy_path():
    from easypoly.geometry import Metric, register_metric
    from easypoly.geometry.registry import METRICS as registry_metrics

    def always_overlap(a7, b7, ia, ib):
        return np.ones(len(ia))

    metric = Metric("test_always_overlap", always_overlap, "overlap", 0.0)
    register_metric(metric)
    try:
        boxes = _boxes([[0, 0, 0, 1, 1, 1, 0], [3, 0, 0, 1, 1, 1, 0]])
        sup = NMS("test_always_overlap", 0.5)
        np.testing.assert_array_equal(sup.keep(boxes), [0])
        with pytest.raises(ValueError, match="kernel"):
            sup.keep(boxes, backend="numba")
    finally:
        del registry_metrics["test_always_overlap"]


def test_empty_and_single():
    assert NMS().keep(Boxes.empty()).size == 0
    np.testing.assert_array_equal(NMS().keep(_boxes([[0, 0, 0, 1, 1, 1, 0]])), [0])


@pytest.mark.parametrize("metric", ["iou_bev", "giou_3d", "a_giou_bev", "d_eucl"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_matches_textbook_oracle(metric, backend):
    boxes = _crowd(3)
    thr = 1.5 if METRICS[metric].is_distance else 0.08
    got = NMS(metric, thr, scale={c: 1.2 for c in BUILTIN_CLASSES}).keep(boxes, backend)
    np.testing.assert_array_equal(got, _oracle(boxes, metric, thr, scale=1.2))


@pytest.mark.parametrize("seed", range(5))
def test_backends_agree_on_crowds(seed):
    boxes = _crowd(seed, n=300, spread=25.0)
    sup = NMS(
        {"bicycle": "a_giou_bev", "bus": "a_giou_bev", "car": "iou_bev", "motorcycle": "giou_bev"},
        0.08,
        scale={"bicycle": 1.4, "car": 1.1},
    )
    np.testing.assert_array_equal(sup.keep(boxes, "numba"), sup.keep(boxes, "numpy"))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(0, 60),
    metric=st.sampled_from(["iou_bev", "iou_3d", "giou_bev", "a_iou_bev", "a_giou_3d", "d_center"]),
    thr=st.floats(0.01, 0.9),
    scale=st.floats(0.8, 1.6),
)
def test_properties(seed, n, metric, thr, scale):
    boxes = _crowd(seed, n=n, spread=6.0)
    if METRICS[metric].is_distance:
        thr *= 3.0
    sup = NMS(metric, thr, scale={c: scale for c in BUILTIN_CLASSES})
    keep = sup.keep(boxes)
    # A sorted subset, no duplicates.
    assert np.all(np.diff(keep) > 0) and np.all((keep >= 0) & (keep < n))
    # Keeps the top-scoring box of every class present.
    for cls in np.unique(boxes.label):
        members = np.flatnonzero(boxes.label == cls)
        assert members[np.argmax(boxes.score[members])] in keep
    # No conflicting pair survives within a class (within the gate).
    b7 = boxes.box7()[keep]
    b7[:, 3:6] *= scale
    lab = boxes.label[keep]
    ia, ib = np.triu_indices(len(keep), 1)
    near = (lab[ia] == lab[ib]) & (np.hypot(*(b7[ia, :2] - b7[ib, :2]).T) <= 5.0)
    values = pair_values(metric, b7, b7, ia[near], ib[near])
    if METRICS[metric].is_distance:
        assert np.all(values >= thr)
    else:
        assert np.all(values <= thr)
    # Classes are independent: NMS of the whole = union of NMS per class.
    union = [
        np.flatnonzero(boxes.label == c)[sup.keep(boxes.take(boxes.label == c))]
        for c in np.unique(boxes.label)
    ]
    expected = np.sort(np.concatenate(union)) if union else np.zeros(0, dtype=np.int64)
    np.testing.assert_array_equal(keep, expected)
    # Both backends agree.
    np.testing.assert_array_equal(sup.keep(boxes, "numpy"), keep)
