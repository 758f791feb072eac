"""Batched torch NMS against brute-force Python loops (Shapely IoU), a numpy implementation of
the same rules, axis-aligned special cases and torchvision's ``nms`` where it imports."""

import math

import numpy as np
import pytest

torch = pytest.importorskip(
    "torch", reason="easypoly.detect needs torch (the 'detect' extra): pip install -e '.[detect]'"
)
pytest.importorskip("shapely", reason="the rotated-IoU oracle needs shapely (the 'dev' extra)")

from detect_reference import (  # noqa: E402
    aabb_iou,
    brute_circle,
    brute_greedy,
    brute_soft,
    np_hierarchical,
    np_soft,
)

from easypoly.detect import (  # noqa: E402
    circle_nms,
    greedy_nms,
    hierarchical_nms,
    soft_nms,
)


def scene(n, seed, classes=3, spread=8.0, yaw=True, duplicates=0.4):
    """Duplicate-rich detections: clusters of jittered copies of a few objects."""
    rng = np.random.default_rng(seed)
    k = max(1, n // 4)
    objects = np.empty((k, 7))
    objects[:, :2] = rng.uniform(-spread, spread, (k, 2))
    objects[:, 2] = rng.uniform(-0.5, 0.5, k)
    objects[:, 3:6] = rng.uniform(0.5, 4.0, (k, 3))
    objects[:, 6] = rng.uniform(-np.pi, np.pi, k) if yaw else 0.0
    pick = rng.integers(0, k, n)
    boxes = objects[pick].copy()
    boxes[:, :2] += rng.normal(0, duplicates, (n, 2))
    boxes[:, 3:6] *= rng.uniform(0.85, 1.15, (n, 3))
    if yaw:
        boxes[:, 6] += rng.normal(0, 0.1, n)
    labels = rng.integers(0, classes, k)[pick]
    scores = rng.uniform(0.0, 1.0, n)
    return boxes, scores, labels


def batch(n, seeds, **kw):
    """(B, n, 7) boxes, (B, n) scores / labels / valid, the last sample padded."""
    parts = [scene(n, s, **kw) for s in seeds]
    boxes = torch.tensor(np.stack([p[0] for p in parts]))
    scores = torch.tensor(np.stack([p[1] for p in parts]))
    labels = torch.tensor(np.stack([p[2] for p in parts]))
    valid = torch.ones(len(seeds), n, dtype=torch.bool)
    valid[-1, n // 2 :] = False
    return boxes, scores, labels, valid


RADIUS = [1.0, 0.6, -1.0]  # class 2: circle NMS off
SIGMA = [0.5, 0.3, 0.8]
THRESHOLD = [0.1, 0.2, 0.05]


def test_circle_nms_equals_the_brute_force_loop():
    boxes, scores, labels, valid = batch(60, [0, 1, 2])
    keep = circle_nms(boxes, scores, labels, RADIUS, valid)
    for b in range(3):
        want = brute_circle(
            boxes[b].tolist(),
            scores[b].tolist(),
            labels[b].tolist(),
            RADIUS.__getitem__,
            valid[b].tolist(),
        )
        assert keep[b].tolist() == want
    assert not bool(keep[-1, 30:].any())  # padding is never kept
    # A single radius for all classes, unbatched inputs.
    one = circle_nms(boxes[0], scores[0], labels[0], 0.8)
    assert one.tolist() == brute_circle(
        boxes[0].tolist(), scores[0].tolist(), labels[0].tolist(), lambda _: 0.8
    )


def test_greedy_nms_equals_the_brute_force_loop():
    boxes, scores, labels, valid = batch(50, [3, 4])
    keep = greedy_nms(boxes, scores, labels, 0.2, valid)
    for b in range(2):
        want = brute_greedy(
            boxes[b].numpy(), scores[b].tolist(), labels[b].tolist(), 0.2, valid=valid[b].tolist()
        )
        assert keep[b].tolist() == want


@pytest.mark.parametrize("ties", [False, True])
def test_soft_nms_equals_bodlas_loop(ties):
    """Dense clusters (the parallel rounds must reproduce the one-by-one loop); with scores
    rounded to 0.1, many exact ties (lower index first)."""
    boxes, scores, labels, valid = batch(40, [5, 6], spread=3.0, duplicates=0.8)
    if ties:
        scores = torch.round(scores, decimals=1)
    result = soft_nms(boxes, scores, labels, SIGMA, THRESHOLD, valid)
    for b in range(2):
        keep, final = brute_soft(
            boxes[b].numpy(),
            scores[b].tolist(),
            labels[b].tolist(),
            SIGMA.__getitem__,
            THRESHOLD.__getitem__,
            valid=valid[b].tolist(),
        )
        assert result.keep[b].tolist() == keep
        np.testing.assert_allclose(result.scores[b].numpy()[keep], np.array(final)[keep], atol=1e-9)
    assert 0 < int(result.keep.sum()) < int(valid.sum())


def test_hierarchical_nms_equals_the_numpy_implementation():
    boxes, scores, labels, valid = batch(80, [7, 8, 9])
    result = hierarchical_nms(boxes, scores, labels, RADIUS, SIGMA, THRESHOLD, valid)
    for b in range(3):
        keep, final = np_hierarchical(
            boxes[b].numpy(),
            scores[b].numpy(),
            labels[b].numpy(),
            RADIUS,
            SIGMA,
            THRESHOLD,
            valid[b].numpy(),
        )
        np.testing.assert_array_equal(result.keep[b].numpy(), keep)
        np.testing.assert_allclose(result.scores[b].numpy()[keep], final[keep], atol=1e-12)
    # Circle NMS suppresses duplicates, Soft-NMS removes more, the threshold applies.
    n_circle = int(circle_nms(boxes, scores, labels, RADIUS, valid).sum())
    assert 0 < int(result.keep.sum()) < n_circle
    thr = torch.tensor(THRESHOLD, dtype=torch.float64)[labels]
    assert bool((result.scores[result.keep] >= thr[result.keep]).all())


def test_hierarchical_nms_thresholding_first_equals_thresholding_last():
    """The paper's order (Circle, Soft-NMS without a threshold, then the threshold)."""
    boxes, scores, labels, valid = batch(60, [10, 11])
    result = hierarchical_nms(boxes, scores, labels, RADIUS, SIGMA, THRESHOLD, valid)
    alive = circle_nms(boxes, scores, labels, RADIUS, valid)
    late = soft_nms(boxes, scores, labels, SIGMA, -math.inf, alive)
    thr = torch.tensor(THRESHOLD, dtype=torch.float64)[labels]
    late_keep = late.keep & (late.scores >= thr)
    assert torch.equal(result.keep, late_keep)
    torch.testing.assert_close(result.scores[late_keep], late.scores[late_keep])
    # And the numpy twin without any pruning agrees as well.
    for b in range(2):
        keep, final = np_soft(
            boxes[b].numpy(),
            scores[b].numpy(),
            labels[b].numpy(),
            SIGMA,
            -np.inf,
            alive[b].numpy(),
        )
        np.testing.assert_array_equal(late.keep[b].numpy(), keep)


def test_soft_nms_on_3d_iou_equals_the_numpy_implementation():
    from easypoly import geometry as tracker_geometry

    boxes, scores, labels, valid = batch(40, [15])
    boxes[..., 2] += torch.randn(
        1, 40, dtype=torch.float64, generator=torch.Generator().manual_seed(0)
    )
    result = soft_nms(boxes, scores, labels, SIGMA, THRESHOLD, valid, iou="3d")
    keep, final = np_soft(
        boxes[0].numpy(),
        scores[0].numpy(),
        labels[0].numpy(),
        SIGMA,
        THRESHOLD,
        valid[0].numpy(),
        iou_fn=tracker_geometry.iou_3d,
    )
    np.testing.assert_array_equal(result.keep[0].numpy(), keep)
    np.testing.assert_allclose(result.scores[0].numpy()[keep], final[keep], atol=1e-12)
    bev = soft_nms(boxes, scores, labels, SIGMA, THRESHOLD, valid)
    assert not torch.allclose(result.scores, bev.scores)  # the height overlap matters


def test_tie_breaking_rules():
    """Equal scores: lower index first, in Circle NMS and Soft-NMS alike."""
    box = [0.0, 0.0, 0.0, 2.0, 4.0, 1.5, 0.0]
    boxes = torch.tensor([box, box, [0.5, 0, 0, 2, 4, 1.5, 0], box], dtype=torch.float64)
    scores = torch.tensor([0.5, 0.9, 0.9, 0.9], dtype=torch.float64)
    labels = torch.zeros(4, dtype=torch.long)
    assert circle_nms(boxes, scores, labels, 1.0).tolist() == [False, True, False, False]
    soft = soft_nms(boxes, scores, labels, 0.5, 0.0)
    assert soft.indices().tolist()[0] == 1
    assert soft.scores[1] == 0.9  # the first selected is never decayed
    assert soft.scores[3] < soft.scores[2] < 0.9  # 3 is identical to 1, 2 only overlaps


def test_axis_aligned_greedy_nms_against_the_extent_formula():
    boxes, scores, labels = scene(80, 12, yaw=False)
    keep = greedy_nms(torch.tensor(boxes), torch.tensor(scores), torch.tensor(labels), 0.3)
    want = brute_greedy(boxes, scores.tolist(), labels.tolist(), 0.3, iou=aabb_iou)
    assert keep.tolist() == want


def _xyxy(boxes):
    return torch.stack(
        [
            boxes[:, 0] - boxes[:, 4] / 2,
            boxes[:, 1] - boxes[:, 3] / 2,
            boxes[:, 0] + boxes[:, 4] / 2,
            boxes[:, 1] + boxes[:, 3] / 2,
        ],
        dim=1,
    )


def _torchvision():
    try:
        import torchvision.ops as ops
    except Exception as error:  # noqa: BLE001 - an import error or torchvision's operator error
        pytest.skip(f"torchvision does not import beside this torch ({type(error).__name__})")
    return ops


def test_greedy_nms_and_iou_equal_torchvision_on_axis_aligned_boxes():
    ops = _torchvision()
    for seed in range(3):
        boxes, scores, labels = scene(120, 20 + seed, yaw=False)
        tb, ts, tl = torch.tensor(boxes), torch.tensor(scores), torch.tensor(labels)
        for thr in (0.1, 0.3, 0.6):
            keep = greedy_nms(tb, ts, tl, thr)
            want = ops.batched_nms(_xyxy(tb), ts, tl, thr)
            assert sorted(torch.nonzero(keep)[:, 0].tolist()) == sorted(want.tolist())
        from easypoly.detect import iou_bev

        torch.testing.assert_close(iou_bev(tb, tb), ops.box_iou(_xyxy(tb), _xyxy(tb)))


def test_options_and_edge_cases():
    boxes, scores, labels, valid = batch(40, [13, 14])
    post = hierarchical_nms(boxes, scores, labels, RADIUS, SIGMA, 0.0, valid, post_max_size=3)
    full = hierarchical_nms(boxes, scores, labels, RADIUS, SIGMA, 0.0, valid)
    for b in range(2):
        assert post.indices()[b].tolist() == full.indices()[b][:3].tolist()
    pre = hierarchical_nms(boxes, scores, labels, RADIUS, SIGMA, 0.0, valid, pre_max_size=5)
    assert int(pre.keep.sum(1).max()) <= 5
    for b in range(2):  # only the five best boxes take part
        top5 = torch.sort(torch.where(valid[b], scores[b], -1.0), descending=True).indices[:5]
        assert set(torch.nonzero(pre.keep[b])[:, 0].tolist()) <= set(top5.tolist())
    # NaN scores are invalid; empty inputs; bad labels.
    s = scores.clone()
    s[0, 0] = float("nan")
    assert not bool(hierarchical_nms(boxes, s, labels, 1.0).keep[0, 0])
    empty = hierarchical_nms(boxes[:, :0], scores[:, :0], labels[:, :0], 1.0)
    assert empty.keep.shape == (2, 0)
    with pytest.raises(ValueError, match="radius has 2 classes"):
        circle_nms(boxes, scores, labels, [1.0, 1.0])
    with pytest.raises(ValueError, match="sigma"):
        soft_nms(boxes, scores, labels, 0.0)
    # float32 inputs keep their dtype.
    r32 = hierarchical_nms(boxes.float(), scores.float(), labels, RADIUS, SIGMA, THRESHOLD)
    assert r32.scores.dtype == torch.float32
