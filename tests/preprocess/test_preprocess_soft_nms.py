"""Circle NMS, Gaussian Soft-NMS and hierarchical NMS of the tracker's pre-processing: against
the torch easypoly.detect versions, the numpy reference and brute-force loops of
tests/detect/detect_reference.py, hand cases, backends, properties and the config kinds."""

import math

import numpy as np
import pytest
from detect.detect_reference import (
    brute_circle,
    brute_soft,
    np_circle,
    np_hierarchical,
    np_soft,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from scenes import make_scene

from easypoly.boxes import Boxes
from easypoly.classes import BUILTIN_CLASSES
from easypoly.config import load_config
from easypoly.errors import InputError
from easypoly.geometry import iou_bev
from easypoly.pipeline.scene import run_scene
from easypoly.preprocess import NMS, CircleNMS, SoftNMS
from easypoly.preprocess.soft_nms import soft_kernel

BACKENDS = ["numba", "numpy"]
K = len(BUILTIN_CLASSES)
#: per class id; class 2 has Circle NMS off
RADIUS = [1.0, 2.5, -1.0, 0.7, 0.4, 3.0, 3.5, 0.9]
SIGMA = [0.5, 0.3, 0.8, 0.5, 0.2, 1.0, 0.5, 0.4]
THRESHOLD = [0.1, 0.2, 0.05, 0.0, 0.15, 0.1, 0.3, 0.12]


def per_class(values):
    return {BUILTIN_CLASSES[i]: v for i, v in enumerate(values)}


def scene(n, seed, classes=K, spread=10.0, ties=False, duplicates=0.5):
    """(boxes (n, 7), scores, labels, Boxes): clusters of jittered copies of a few objects of
    ``classes`` classes; with ``ties`` the scores take 6 values only."""
    rng = np.random.default_rng(seed)
    k = max(1, n // 4)
    obj = np.empty((k, 7))
    obj[:, :2] = rng.uniform(-spread, spread, (k, 2))
    obj[:, 2] = rng.uniform(-0.5, 0.5, k)
    obj[:, 3:6] = rng.uniform(0.5, 4.0, (k, 3))
    obj[:, 6] = rng.uniform(-np.pi, np.pi, k)
    pick = rng.integers(0, k, n)
    b7 = obj[pick]
    b7[:, :2] += rng.normal(0.0, duplicates, (n, 2))
    b7[:, 3:6] *= rng.uniform(0.85, 1.15, (n, 3))
    b7[:, 6] = (b7[:, 6] + rng.normal(0.0, 0.1, n) + np.pi) % (2 * np.pi) - np.pi
    labels = rng.integers(0, classes, k)[pick]
    scores = rng.choice(np.linspace(0.05, 0.95, 6), n) if ties else rng.uniform(0.0, 1.0, n)
    boxes = Boxes.from_arrays(b7[:, :3], b7[:, 3:6], b7[:, 6], score=scores, label=labels)
    return boxes.box7(), boxes.score, boxes.label, boxes


def _mask(keep, n):
    out = np.zeros(n, dtype=bool)
    out[keep] = True
    return out


# ------------------------------------------------------------------ against easypoly.detect


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("ties", [False, True])
def test_equals_the_torch_detect_versions(backend, ties):
    torch = pytest.importorskip("torch", reason="easypoly.detect needs torch (the detect extra)")
    from easypoly.detect import circle_nms, hierarchical_nms, soft_nms

    circle = CircleNMS(per_class(RADIUS))
    soft = SoftNMS(per_class(SIGMA), per_class(THRESHOLD))
    hier = SoftNMS(per_class(SIGMA), per_class(THRESHOLD), radius=per_class(RADIUS))
    for seed in range(12):
        b7, s, lab, boxes = scene(90, seed, ties=ties)
        tb, ts, tl = torch.tensor(b7), torch.tensor(s), torch.tensor(lab)
        want = circle_nms(tb, ts, tl, RADIUS).numpy()
        np.testing.assert_array_equal(_mask(circle.keep(boxes), len(s)), want)
        for ours, theirs in (
            (soft, soft_nms(tb, ts, tl, SIGMA, THRESHOLD)),
            (hier, hierarchical_nms(tb, ts, tl, RADIUS, SIGMA, THRESHOLD)),
        ):
            keep, scores = ours.select(boxes, backend)
            np.testing.assert_array_equal(_mask(keep, len(s)), theirs.keep.numpy())
            np.testing.assert_allclose(scores, theirs.scores.numpy()[keep], rtol=1e-12, atol=0)


# ------------------------------------------------------------------ against the references


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", range(8))
def test_equals_the_numpy_reference(backend, seed):
    b7, s, lab, boxes = scene(120, seed, ties=seed % 2 == 1, spread=14.0)
    valid = np.ones(len(s), dtype=bool)
    got = CircleNMS(per_class(RADIUS)).keep(boxes)
    np.testing.assert_array_equal(_mask(got, len(s)), np_circle(b7, s, lab, RADIUS, valid))
    for radius, reference in (
        (None, np_soft(b7, s, lab, SIGMA, THRESHOLD, valid)),
        (RADIUS, np_hierarchical(b7, s, lab, RADIUS, SIGMA, THRESHOLD, valid)),
    ):
        sup = SoftNMS(per_class(SIGMA), per_class(THRESHOLD), radius=radius and per_class(radius))
        keep, scores = sup.select(boxes, backend)
        want_keep, want_scores = reference
        np.testing.assert_array_equal(_mask(keep, len(s)), want_keep)
        np.testing.assert_allclose(scores, want_scores[keep], rtol=1e-12, atol=0)


@pytest.mark.parametrize("seed", range(4))
def test_equals_brute_force_loops_with_shapely_iou(seed):
    pytest.importorskip("shapely", reason="the rotated-IoU oracle needs shapely (the dev extra)")
    b7, s, lab, boxes = scene(36, seed, classes=3, spread=5.0, ties=seed >= 2)
    radius, sigma, thr = RADIUS[:3], SIGMA[:3], THRESHOLD[:3]
    want = brute_circle(b7.tolist(), s.tolist(), lab.tolist(), radius.__getitem__)
    assert _mask(CircleNMS(per_class(radius)).keep(boxes), len(s)).tolist() == want
    want_keep, want_scores = brute_soft(
        b7.tolist(), s.tolist(), lab.tolist(), sigma.__getitem__, thr.__getitem__
    )
    for backend in BACKENDS:
        keep, scores = SoftNMS(per_class(sigma), per_class(thr)).select(boxes, backend)
        assert _mask(keep, len(s)).tolist() == want_keep
        np.testing.assert_allclose(scores, np.asarray(want_scores)[keep], rtol=1e-9)


def test_scale_enlarges_the_boxes_for_the_iou():
    b7, s, lab, boxes = scene(80, 3, classes=2)
    factor = {"bicycle": 1.4, "bus": 0.8}
    enlarged = b7.copy()
    enlarged[:, 3:6] *= np.where(lab == 0, 1.4, 0.8)[:, None]
    valid = np.ones(len(s), dtype=bool)
    keep, scores = SoftNMS(0.5, 0.1, scale=factor).select(boxes)
    want_keep, want_scores = np_soft(enlarged, s, lab, 0.5, 0.1, valid)
    np.testing.assert_array_equal(_mask(keep, len(s)), want_keep)
    np.testing.assert_allclose(scores, want_scores[keep], rtol=1e-12)
    assert not np.array_equal(keep, SoftNMS(0.5, 0.1).keep(boxes))


# ------------------------------------------------------------------ hand cases


def _boxes(rows, scores, names=None):
    rows = np.asarray(rows, dtype=float).reshape(-1, 7)
    labels = [BUILTIN_CLASSES.index(c) for c in (names or ["car"] * len(rows))]
    return Boxes.from_arrays(rows[:, :3], rows[:, 3:6], rows[:, 6], score=scores, label=labels)


def test_hand_cases():
    car = [0.0, 0.0, 0.0, 2.0, 4.0, 1.5, 0.0]
    near = [1.0, 0.0, 0.0, 2.0, 4.0, 1.5, 0.0]  # IoU with car: 6 / 10 = 0.6
    boxes = _boxes([car, near, [2.0, 0, 0, 2, 4, 1.5, 0], car], [0.9, 0.8, 0.7, 0.9], None)
    # Circle: d <= r suppresses (box 2 lies exactly 2 m from box 0); ties: lower index first.
    np.testing.assert_array_equal(CircleNMS(2.0).keep(boxes), [0])
    np.testing.assert_array_equal(CircleNMS(1.5).keep(boxes), [0, 2])
    np.testing.assert_array_equal(CircleNMS(0.0).keep(boxes), [0, 1, 2])  # box 3 = box 0
    np.testing.assert_array_equal(CircleNMS(-1.0).keep(boxes), [0, 1, 2, 3])
    # Soft (IoU 0.6 between neighbours 1 m apart, 1/3 for 2 m, 1 for the copy): 0 is selected
    # (a tie with 3: the lower index), then 2 (0.7 f3 > 0.8 f6), then 1, then 3.
    f6, f3 = math.exp(-(0.6**2) / 0.5), math.exp(-((1 / 3) ** 2) / 0.5)
    keep, scores = SoftNMS(0.5, 0.0).select(boxes)
    np.testing.assert_array_equal(keep, [0, 1, 2, 3])
    want = [0.9, 0.8 * f6 * f6, 0.7 * f3, 0.9 * math.exp(-2.0) * f3 * f6]
    np.testing.assert_allclose(scores, want, rtol=1e-12)
    # With threshold 0.1 box 3 falls below it once 2 is selected (0.9 e^-2 f3 = 0.0975).
    keep, scores = SoftNMS(0.5, 0.1).select(boxes)
    np.testing.assert_array_equal(keep, [0, 1, 2])
    np.testing.assert_allclose(scores, want[:3], rtol=1e-12)
    # Other classes and classes without a value are left alone.
    mixed = _boxes([car, car, car], [0.9, 0.8, 0.05], ["car", "truck", "truck"])
    keep, scores = SoftNMS({"car": 0.5}, {"car": 0.1}).select(mixed)
    np.testing.assert_array_equal(keep, [0, 1, 2])
    np.testing.assert_array_equal(scores, [0.9, 0.8, 0.05])
    np.testing.assert_array_equal(CircleNMS({"car": 5.0}).keep(mixed), [0, 1, 2])


def test_empty_single_and_select_shapes():
    for sup in (CircleNMS(1.0), SoftNMS(0.5, 0.1), SoftNMS(0.5, 0.1, radius=1.0)):
        keep, scores = sup.select(Boxes.empty())
        assert keep.dtype == np.int64 and keep.size == 0
        assert scores is None or scores.size == 0
        one = _boxes([[0, 0, 0, 1, 1, 1, 0]], [0.5])
        np.testing.assert_array_equal(sup.keep(one), [0])
        assert len(sup(one)) == 1
    low = _boxes([[0, 0, 0, 1, 1, 1, 0]], [0.05])
    assert SoftNMS(0.5, 0.1).keep(low).size == 0
    # greedy NMS: select = (keep, None)
    _, _, _, boxes = scene(60, 1)
    sup = NMS("iou_bev", 0.08, scale={"bicycle": 1.4})
    keep, scores = sup.select(boxes)
    assert scores is None and keep.dtype == np.int64
    np.testing.assert_array_equal(keep, sup.keep(boxes))
    # calling SoftNMS gives the kept boxes with their new scores
    soft = SoftNMS(0.5, 0.1, radius=1.0)
    keep, scores = soft.select(boxes)
    out = soft(boxes)
    np.testing.assert_array_equal(out.score, scores)
    np.testing.assert_array_equal(out.center, boxes.center[keep])


def test_bad_settings():
    with pytest.raises(ValueError, match="sigma"):
        SoftNMS(0.0)
    with pytest.raises(ValueError, match="scale"):
        SoftNMS(0.5, scale={"car": -1.0})
    with pytest.raises(ValueError, match="threshold"):
        SoftNMS(0.5, float("nan"))
    with pytest.raises(InputError, match="unknown class"):
        CircleNMS({"lorry": 1.0})
    with pytest.raises(ValueError, match="backend"):
        SoftNMS().select(Boxes.empty(), backend="cuda")


# ------------------------------------------------------------------ backends


@pytest.mark.parametrize("seed", range(4))
def test_backends_agree_on_big_crowds(seed):
    _, _, _, boxes = scene(400, seed, spread=20.0, ties=seed % 2 == 0, duplicates=0.8)
    sup = SoftNMS(per_class(SIGMA), per_class(THRESHOLD), radius=per_class(RADIUS))
    k_heap, s_heap = sup.select(boxes, "numba")
    k_rounds, s_rounds = sup.select(boxes, "numpy")
    np.testing.assert_array_equal(k_heap, k_rounds)
    np.testing.assert_allclose(s_heap, s_rounds, rtol=1e-12, atol=0)


def test_the_heap_kernel_runs_the_same_as_plain_python():
    rng = np.random.default_rng(5)
    n = 60
    cur = rng.choice([0.3, 0.5, 0.9], n)
    thr = np.full(n, 0.2)
    ia, ib = np.triu_indices(n, 1)
    near = rng.random(ia.size) < 0.1
    a = np.concatenate([ia[near], ib[near]]).astype(np.int64)
    b = np.concatenate([ib[near], ia[near]]).astype(np.int64)
    f = np.tile(rng.uniform(0.3, 1.0, int(near.sum())), 2)
    order = np.argsort(a, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(a, minlength=n), out=indptr[1:])
    outs = []
    for fn in (soft_kernel, soft_kernel.py_func):
        c, sel = cur.copy(), np.zeros(n, dtype=bool)
        fn(c, thr, indptr, b[order], f[order], sel)
        outs.append((c, sel))
    np.testing.assert_array_equal(outs[0][1], outs[1][1])
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    assert outs[0][1].sum() > 1 and (outs[0][0] < cur).any()


# ------------------------------------------------------------------ properties

scenes_st = st.tuples(st.integers(0, 10_000), st.integers(0, 70), st.booleans())


@settings(max_examples=40, deadline=None)
@given(case=scenes_st, sigma=st.floats(0.05, 2.0), thr=st.floats(-0.1, 0.6))
def test_soft_nms_properties(case, sigma, thr):
    seed, n, ties = case
    b7, s, lab, boxes = scene(n, seed, classes=3, spread=6.0, ties=ties)
    sup = SoftNMS(sigma, thr)
    keep, scores = sup.select(boxes)
    assert keep.dtype == np.int64 and np.all(np.diff(keep) > 0)
    # never raises a score; every kept score is at or above the threshold
    assert np.all(scores <= s[keep]) and np.all(scores >= thr)
    # the best box of each class is kept with its score (ties: the lower index)
    for c in np.unique(lab[s >= thr]):
        members = np.flatnonzero((lab == c) & (s >= thr))
        best = members[np.argmax(s[members])]
        assert scores[np.searchsorted(keep, best)] == s[best]
    # a box that overlaps no other of its class keeps its score
    iou = iou_bev(b7, b7) * (lab[:, None] == lab[None, :])
    np.fill_diagonal(iou, 0.0)
    lonely = np.flatnonzero(iou.max(axis=1, initial=0.0) <= 0.0)
    lonely = lonely[s[lonely] >= thr]
    assert np.isin(lonely, keep).all()
    np.testing.assert_array_equal(scores[np.searchsorted(keep, lonely)], s[lonely])
    # without a threshold nothing is dropped
    np.testing.assert_array_equal(SoftNMS(sigma, -np.inf).keep(boxes), np.arange(n))
    # classes are independent
    union = [np.flatnonzero(lab == c)[sup.keep(boxes.take(lab == c))] for c in np.unique(lab)]
    expected = np.sort(np.concatenate(union)) if union else np.zeros(0, dtype=np.int64)
    np.testing.assert_array_equal(keep, expected)
    # both backends
    k2, s2 = sup.select(boxes, "numpy")
    np.testing.assert_array_equal(k2, keep)
    np.testing.assert_allclose(s2, scores, rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(case=scenes_st, radius=st.floats(0.0, 4.0))
def test_circle_nms_properties(case, radius):
    seed, n, ties = case
    b7, s, lab, boxes = scene(n, seed, classes=3, spread=6.0, ties=ties)
    keep = CircleNMS(radius).keep(boxes)
    kept = _mask(keep, n)
    d2 = (b7[:, None, 0] - b7[None, :, 0]) ** 2 + (b7[:, None, 1] - b7[None, :, 1]) ** 2
    close = (d2 <= radius * radius) & (lab[:, None] == lab[None, :])
    np.fill_diagonal(close, False)
    # no two kept boxes of a class are within the radius ...
    assert not close[np.ix_(keep, keep)].any()
    # ... and every suppressed box is within the radius of a kept box that comes before it
    order = np.lexsort((np.arange(n), -s))
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    before = rank[:, None] < rank[None, :]
    for j in np.flatnonzero(~kept):
        assert (close[:, j] & before[:, j] & kept).any()
    # radius 0 keeps every box but exact copies of a centre; a negative radius keeps all
    at_zero = CircleNMS(0.0).keep(boxes)
    same = (d2 == 0.0) & (lab[:, None] == lab[None, :]) & before
    np.testing.assert_array_equal(at_zero, np.flatnonzero(~same.any(axis=0)))
    np.testing.assert_array_equal(CircleNMS(-1.0).keep(boxes), np.arange(n))


def test_circle_with_radius_0_keeps_boxes_with_distinct_centres():
    _, _, _, boxes = scene(80, 2)
    np.testing.assert_array_equal(CircleNMS(0.0).keep(boxes), np.arange(80))


@settings(max_examples=30, deadline=None)
@given(case=scenes_st, radius=st.floats(0.0, 3.0), sigma=st.floats(0.1, 1.0))
def test_hierarchical_properties(case, radius, sigma):
    seed, n, ties = case
    _, s, _, boxes = scene(n, seed, classes=3, spread=6.0, ties=ties)
    hier = SoftNMS(sigma, 0.1, radius=radius)
    keep, scores = hier.select(boxes)
    # a subset of the circle survivors among the boxes at or above the threshold
    above = np.flatnonzero(s >= 0.1)
    circled = above[CircleNMS(radius).keep(boxes.take(above))]
    assert np.isin(keep, circled).all()
    # = Soft-NMS of those survivors
    k2, s2 = SoftNMS(sigma, 0.1).select(boxes.take(circled))
    np.testing.assert_array_equal(circled[k2], keep)
    np.testing.assert_allclose(s2, scores, rtol=1e-12)
    # distinct scores: the result does not depend on the input order
    if len(np.unique(s)) == n and n:
        perm = np.random.default_rng(seed).permutation(n)
        kp, sp = hier.select(boxes.take(perm))
        np.testing.assert_array_equal(np.sort(perm[kp]), keep)
        np.testing.assert_allclose(sp[np.argsort(perm[kp])], scores, rtol=1e-12)


# ------------------------------------------------------------------ config


def test_config_kinds_build_their_nms():
    c = load_config("easypoly")
    assert c.preprocess.nms.kind == "greedy"
    classes = c.classes
    for kind, cls in (
        ("greedy", NMS),
        ("scale", NMS),
        ("circle", CircleNMS),
        ("soft", SoftNMS),
        ("hierarchical", SoftNMS),
    ):
        sup = load_config("easypoly", {"preprocess.nms.kind": kind}).preprocess.nms_filter(classes)
        assert type(sup) is cls
    hier = load_config(
        "easypoly",
        {
            "preprocess.nms.kind": "hierarchical",
            "preprocess.nms.circle_radius.car": 1.5,
            "preprocess.nms.soft_sigma": 0.3,
            "preprocess.nms.soft_threshold.pedestrian": 0.2,
        },
    ).preprocess.nms_filter(classes)
    assert hier.radius["car"] == 1.5 and hier.radius["truck"] == pytest.approx(math.sqrt(12), 1e-3)
    assert set(hier.sigma.values()) == {0.3} and hier.threshold["pedestrian"] == 0.2
    assert hier.scale["bicycle"] == 1.4  # the preset's Scale-NMS factors
    soft = load_config("easypoly", {"preprocess.nms.kind": "soft"}).preprocess.nms_filter(classes)
    assert soft.radius is None


def test_config_greedy_kinds_are_todays_nms():
    _, _, _, boxes = scene(200, 4, spread=20.0)
    for preset in ("easypoly", "fastpoly"):
        c = load_config(preset)
        n = c.preprocess.nms
        today = NMS(
            n.metric.resolve(c.classes),
            n.threshold.resolve(c.classes),
            n.scale.resolve(c.classes),
            n.gate_distance,
        ).keep(boxes)
        for kind in ("greedy", "scale"):
            cfg = load_config(preset, {"preprocess.nms.kind": kind})
            np.testing.assert_array_equal(cfg.preprocess.nms_filter(c.classes).keep(boxes), today)


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"preprocess.nms.kind": "fancy"}, "kind"),
        ({"preprocess.nms.kind": "scale", "preprocess.nms.scale": 1.0}, "scale factor"),
        ({"preprocess.nms.soft_sigma": 0.0}, "soft_sigma"),
        ({"preprocess.nms.soft_sigma.car": -1.0}, "soft_sigma"),
        ({"preprocess.nms.soft_threshold": float("nan")}, "soft_threshold"),
        ({"preprocess.nms.circle_radius.lorry": 1.0}, "circle_radius"),
        ({"preprocess.nms.circle_radius": True}, "circle_radius"),
    ],
)
def test_config_rejects(overrides, match):
    with pytest.raises(InputError, match=match):
        load_config("easypoly", overrides)


@pytest.mark.parametrize("kind", ["circle", "soft", "hierarchical"])
def test_every_kind_runs_through_the_tracker(kind):
    sc = make_scene("s", 3, frames=10, objects=8, noise=0.3)
    base = run_scene(load_config("easypoly"), sc)
    other = run_scene(load_config("easypoly", {"preprocess.nms.kind": kind}), sc)
    assert len(other.tracks) == len(base.tracks) == 10
    assert sum(len(t) for t in other.tracks) > 0
