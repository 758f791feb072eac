"""Rotated BEV / 3D IoU in torch (polygon clipping) against Shapely, the tracker's numpy
geometry and the axis-aligned formula; points in boxes; float32; batch dimensions."""

import math

import numpy as np
import pytest

torch = pytest.importorskip(
    "torch", reason="easypoly.detect needs torch (the 'detect' extra): pip install -e '.[detect]'"
)
pytest.importorskip("shapely", reason="the rotated-IoU oracle needs shapely (the 'dev' extra)")

from detect_reference import aabb_iou, polygon, shapely_iou  # noqa: E402

from easypoly import geometry as tracker_geometry  # noqa: E402
from easypoly.detect import (  # noqa: E402
    bev_overlap,
    corners_3d,
    corners_bev,
    iou_3d,
    iou_bev,
    iou_bev_aligned,
    points_in_boxes,
)


def random_boxes(n, seed, spread=4.0, yaw=True):
    rng = np.random.default_rng(seed)
    b = np.empty((n, 7))
    b[:, :2] = rng.uniform(-spread, spread, (n, 2))
    b[:, 2] = rng.uniform(-1, 1, n)
    b[:, 3:6] = rng.uniform(0.3, 5.0, (n, 3))
    b[:, 6] = rng.uniform(-np.pi, np.pi, n) if yaw else 0.0
    return b


def special_pairs():
    """Identical, yaw + pi, contained, shared edges, touching corners, crossing, far apart."""
    base = np.array([0.0, 0.0, 0.0, 2.0, 4.0, 1.5, 0.3])
    c, s = math.cos(0.3), math.sin(0.3)
    others = [
        base,
        base + [0, 0, 0, 0, 0, 0, np.pi],
        base * [1, 1, 1, 0.5, 0.5, 1, 1],
        base + [4 * c, 4 * s, 0, 0, 0, 0, 0],  # touching along a short edge
        base + [2 * c, 2 * s, 0, 0, 0, 0, 0],  # half overlap
        base + [-2 * s, 2 * c, 0, 0, 0, 0, 0],  # touching along a long edge
        base + [-1 * s, 1 * c, 0, 0, 0, 0, 0],  # shared long edge direction, half overlap
        base + [4 * c - 2 * s, 4 * s + 2 * c, 0, 0, 0, 0, 0],  # touching at a corner
        base + [0, 0, 0, 0, 0, 0, np.pi / 2],  # a cross
        base + [0, 0, 0, 0, 0, 0, np.pi / 4],
        base + [0.5, 0.0, 0, 0, 0, 0, 1e-9],  # almost parallel
        base + [30.0, 0.0, 0, 0, 0, 0, 0],  # far apart
    ]
    return np.stack([base] * len(others)), np.stack(others)


def test_rotated_bev_iou_matches_shapely_on_random_and_degenerate_pairs():
    a = random_boxes(300, 0)
    b = random_boxes(300, 1)
    sa, sb = special_pairs()
    a, b = np.concatenate([a, sa]), np.concatenate([b, sb])
    got = iou_bev_aligned(torch.tensor(a), torch.tensor(b)).numpy()
    want = np.array([shapely_iou(x, y) for x, y in zip(a, b, strict=True)])
    np.testing.assert_allclose(got, want, atol=1e-9)
    area = bev_overlap(torch.tensor(a), torch.tensor(b)).numpy()
    want_area = [polygon(x).intersection(polygon(y)).area for x, y in zip(a, b, strict=True)]
    np.testing.assert_allclose(area, want_area, atol=1e-9)
    assert got[300] == pytest.approx(1.0, abs=1e-12)  # identical boxes
    assert got[301] == pytest.approx(1.0, abs=1e-12)  # yaw + pi


def test_pairwise_iou_matches_the_tracker_geometry_in_bev_and_3d():
    a, b = random_boxes(60, 2), random_boxes(50, 3)
    ta, tb = torch.tensor(a), torch.tensor(b)
    np.testing.assert_allclose(iou_bev(ta, tb).numpy(), tracker_geometry.iou_bev(a, b), atol=1e-9)
    np.testing.assert_allclose(iou_3d(ta, tb).numpy(), tracker_geometry.iou_3d(a, b), atol=1e-9)


def test_axis_aligned_iou_equals_the_extent_formula():
    a, b = random_boxes(200, 4, yaw=False), random_boxes(200, 5, yaw=False)
    got = iou_bev_aligned(torch.tensor(a), torch.tensor(b)).numpy()
    np.testing.assert_allclose(got, [aabb_iou(x, y) for x, y in zip(a, b, strict=True)], atol=1e-12)
    # A quarter turn swaps the extents: the same rectangle as w <-> l at yaw 0.
    turned = a.copy()
    turned[:, [3, 4]] = a[:, [4, 3]]
    turned[:, 6] = np.pi / 2
    got = iou_bev_aligned(torch.tensor(turned), torch.tensor(b)).numpy()
    np.testing.assert_allclose(got, [aabb_iou(x, y) for x, y in zip(a, b, strict=True)], atol=1e-12)


def test_float32_and_batch_dimensions():
    a = random_boxes(80, 6)
    want = tracker_geometry.iou_bev(a, a)
    got32 = iou_bev(torch.tensor(a, dtype=torch.float32), torch.tensor(a, dtype=torch.float32))
    assert got32.dtype == torch.float32
    np.testing.assert_allclose(got32.numpy(), want, atol=1e-4)
    batch = torch.tensor(np.stack([a[:40], a[40:]]))  # (2, 40, 7)
    got = iou_bev(batch, batch).numpy()
    np.testing.assert_allclose(got[0], want[:40, :40], atol=1e-9)
    np.testing.assert_allclose(got[1], want[40:, 40:], atol=1e-9)
    # Offsets far from the origin (global coordinates): centred clipping keeps the precision.
    far = a.copy()
    far[:, :2] += [1500.0, -2300.0]
    np.testing.assert_allclose(
        iou_bev(torch.tensor(far), torch.tensor(far)).numpy(), want, atol=1e-9
    )
    assert iou_bev(batch[:, :0], batch).shape == (2, 0, 40)


def test_candidates_restrict_the_pairs():
    a = torch.tensor(random_boxes(30, 7, spread=1.0))
    mask = torch.rand(30, 30, generator=torch.Generator().manual_seed(0)) < 0.5
    full = iou_bev(a, a)
    part = iou_bev(a, a, candidates=mask)
    assert torch.equal(part, torch.where(mask, full, torch.zeros_like(full)))


def test_corners_match_the_tracker_geometry():
    b = random_boxes(20, 8)
    np.testing.assert_allclose(
        corners_bev(torch.tensor(b)).numpy(), tracker_geometry.corners_bev(b)
    )
    np.testing.assert_allclose(corners_3d(torch.tensor(b)).numpy(), tracker_geometry.corners_3d(b))


def test_points_in_boxes_against_shapely_and_heights():
    from shapely.geometry import Point

    boxes = random_boxes(6, 9, spread=3.0)
    rng = np.random.default_rng(10)
    pts = np.c_[rng.uniform(-6, 6, (2000, 2)), rng.uniform(-2, 2, 2000)]
    got = points_in_boxes(torch.tensor(pts), torch.tensor(boxes)).numpy()
    for m, box in enumerate(boxes):
        poly = polygon(box)
        want = np.array([poly.contains(Point(p[0], p[1])) for p in pts])
        want &= np.abs(pts[:, 2] - box[2]) <= box[5] / 2
        np.testing.assert_array_equal(got[:, m], want)
    # Corners and the centre are inside (the surface counts).
    corners = corners_3d(torch.tensor(boxes))
    shrunk = boxes[:, :3][:, None] + 0.999999 * (corners.numpy() - boxes[:, None, :3])
    for m in range(len(boxes)):
        inside = points_in_boxes(torch.tensor(shrunk[m]), torch.tensor(boxes[m : m + 1]))
        assert bool(inside.all())
