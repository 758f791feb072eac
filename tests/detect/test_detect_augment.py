"""Augmentation properties (Hypothesis): flips are involutions, the double flip is the rotation
by pi, boxes move with their points, augmented points projected through the recorded transform
land on the original pixels, and ground-truth sampling never pastes overlapping objects."""

import math

import numpy as np
import pytest

torch = pytest.importorskip(
    "torch", reason="easypoly.detect needs torch (the 'detect' extra): pip install -e '.[detect]'"
)
pytest.importorskip("shapely", reason="the overlap oracle needs shapely (the 'dev' extra)")

from detect_reference import polygon  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from easypoly.datasets.kitti.calib import KittiCalibration  # noqa: E402
from easypoly.detect import (  # noqa: E402
    GlobalAugmentation,
    GTDatabase,
    LidarSample,
    corners_bev,
    double_flip_views,
    flip,
    kitti_lidar_to_image,
    points_in_boxes,
    project_points,
    rotate,
    sample_ground_truth,
    scale,
    transform_sample,
    translate,
)

AXES = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])  # LiDAR (x fwd, y left, z up) -> camera
CALIB = KittiCalibration(
    np.array([[720.0, 0, 610, 45], [0, 720, 173, 0.2], [0, 0, 1, 0.003]]),
    np.eye(3),
    np.c_[AXES, [0.0, -0.08, -0.27]],
)
IMAGE = (1242, 375)


def make_boxes(rng, m, spread=20.0):
    b = np.zeros((m, 9))
    b[:, 0] = rng.uniform(3, spread, m)
    b[:, 1] = rng.uniform(-spread / 2, spread / 2, m)
    b[:, 2] = rng.uniform(-1.5, 0.0, m)
    b[:, 3:6] = rng.uniform(0.5, 3.0, (m, 3))
    b[:, 6] = rng.uniform(-np.pi, np.pi, m)
    b[:, 7:9] = rng.normal(0, 5, (m, 2))
    return b


def points_inside(rng, boxes, per_box):
    """Points strictly inside each box (local coordinates within 0.99 of the half sizes)."""
    out = []
    for b in boxes:
        local = rng.uniform(-0.495, 0.495, (per_box, 3)) * [b[4], b[3], b[5]]
        c, s = math.cos(b[6]), math.sin(b[6])
        xy = np.c_[c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]]
        out.append(np.c_[xy + b[:2], local[:, 2] + b[2]])
    return np.concatenate(out)


def make_sample(seed, m=5, n_free=200, per_box=20):
    rng = np.random.default_rng(seed)
    boxes = make_boxes(rng, m)
    free = np.c_[rng.uniform(-30, 30, (n_free, 2)), rng.uniform(-2, 2, n_free)]
    xyz = np.concatenate([points_inside(rng, boxes, per_box), free])
    points = np.c_[xyz, rng.uniform(0, 1, len(xyz))]  # one feature column (intensity)
    return LidarSample(
        points=torch.tensor(points),
        boxes=torch.tensor(boxes),
        labels=torch.tensor(rng.integers(0, 3, m)),
        lidar_to_image=torch.stack([kitti_lidar_to_image(CALIB)] * 2),  # K = 2 cameras
    )


OPS = st.lists(
    st.one_of(
        st.tuples(st.just("flip"), st.sampled_from(["x", "y", "xy"])),
        st.tuples(st.just("rotate"), st.floats(-math.pi, math.pi)),
        st.tuples(st.just("scale"), st.floats(0.5, 2.0)),
        st.tuples(st.just("translate"), st.tuples(*[st.floats(-5, 5)] * 3)),
        st.tuples(st.just("random"), st.integers(0, 1000)),
    ),
    min_size=1,
    max_size=6,
)


def apply_ops(sample, ops):
    for op, arg in ops:
        if op == "flip":
            sample = flip(sample, arg)
        elif op == "rotate":
            sample = rotate(sample, arg)
        elif op == "scale":
            sample = scale(sample, arg)
        elif op == "translate":
            sample = translate(sample, arg)
        else:
            sample = GlobalAugmentation()(sample, torch.Generator().manual_seed(arg))
    return sample


def assert_same_boxes(a, b, atol=1e-9):
    torch.testing.assert_close(a[:, :6], b[:, :6], atol=atol, rtol=0)
    torch.testing.assert_close(torch.cos(a[:, 6]), torch.cos(b[:, 6]), atol=atol, rtol=0)
    torch.testing.assert_close(torch.sin(a[:, 6]), torch.sin(b[:, 6]), atol=atol, rtol=0)
    torch.testing.assert_close(a[:, 7:], b[:, 7:], atol=atol, rtol=0)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), axis=st.sampled_from(["x", "y", "xy"]))
def test_a_flip_twice_is_the_identity(seed, axis):
    s = make_sample(seed)
    twice = flip(flip(s, axis), axis)
    assert torch.equal(twice.points, s.points)
    assert_same_boxes(twice.boxes, s.boxes, atol=1e-12)
    assert torch.equal(twice.transform, torch.eye(4, dtype=torch.float64))
    once = flip(s, axis)
    assert bool((once.boxes[:, 6] >= -math.pi).all() & (once.boxes[:, 6] < math.pi).all())
    assert not torch.allclose(once.points, s.points)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_the_double_flip_is_the_rotation_by_pi(seed):
    s = make_sample(seed)
    both, turned = flip(s, "xy"), rotate(s, math.pi)
    torch.testing.assert_close(both.points, turned.points, atol=1e-12, rtol=0)
    assert_same_boxes(both.boxes, turned.boxes)
    assert_same_boxes(flip(flip(s, "x"), "y").boxes, both.boxes)
    views = double_flip_views(s)
    assert len(views) == 4 and views[0] is s


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), ops=OPS)
def test_augmented_points_project_onto_the_original_pixels(seed, ops):
    s = make_sample(seed)
    aug = apply_ops(s, ops)
    want = project_points(s.points, s.lidar_to_image, IMAGE)
    got = project_points(aug.points, aug.lidar_to_image, IMAGE, transform=aug.transform)
    via_sample = project_points(aug.points, aug.image_projection(), IMAGE)
    assert bool(want.mask.any())
    for proj in (got, via_sample):
        # Depths differ by rounding only; points within 1e-9 m of the near plane may flip.
        assert torch.equal(proj.mask, want.mask)
        torch.testing.assert_close(proj.uv[want.mask], want.uv[want.mask], atol=1e-6, rtol=0)
        torch.testing.assert_close(proj.depth, want.depth, atol=1e-9, rtol=0)
    torch.testing.assert_close(
        (aug.inverse_transform @ aug.transform),
        torch.eye(4, dtype=torch.float64),
        atol=1e-12,
        rtol=0,
    )


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), ops=OPS)
def test_boxes_move_with_their_points(seed, ops):
    s = make_sample(seed, per_box=30)
    aug = apply_ops(s, ops)
    inside = points_in_boxes(s.points, s.boxes)
    torch.testing.assert_close(points_in_boxes(aug.points, aug.boxes), inside, atol=0, rtol=0)
    m = aug.transform
    # Corners: the transformed corners are the corners of the transformed box (as a set).
    cs = corners_bev(s.boxes)  # (M, 4, 2)
    moved = cs @ m[:2, :2].T + m[:2, 3]
    new = corners_bev(aug.boxes)
    dist = (moved[:, :, None] - new[:, None]).norm(dim=-1)  # (M, 4, 4)
    assert float(dist.min(dim=2).values.max()) < 1e-9
    # Velocity: where the centre is dt later moves to the new centre + new velocity * dt.
    later = torch.cat([s.boxes[:, :2] + 0.5 * s.boxes[:, 7:9], s.boxes[:, 2:3]], 1)
    later_moved = later @ m[:3, :3].T + m[:3, 3]
    want = aug.boxes[:, :2] + 0.5 * aug.boxes[:, 7:9]
    torch.testing.assert_close(later_moved[:, :2], want, atol=1e-9, rtol=0)
    assert torch.equal(aug.points[:, 3], s.points[:, 3])  # features ride along unchanged


def test_global_augmentation_is_reproducible_and_a_similarity():
    aug = GlobalAugmentation(rotation_range=(-0.3, 0.3), scale_range=(0.9, 1.1))
    a = aug.sample_matrix(torch.Generator().manual_seed(5))
    b = aug.sample_matrix(torch.Generator().manual_seed(5))
    assert torch.equal(a, b)
    for seed in range(20):
        m = aug.sample_matrix(torch.Generator().manual_seed(seed))
        s = math.sqrt(abs(float(torch.det(m[:2, :2]))))
        assert 0.9 <= s <= 1.1 and math.isclose(float(m[2, 2]), s)
    shear = torch.eye(4, dtype=torch.float64)
    shear[0, 1] = 0.3
    with pytest.raises(ValueError, match="rotation/reflection"):
        transform_sample(make_sample(0), shear)


def _database(seed, scenes=4, per_scene=8):
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(scenes):
        boxes = make_boxes(rng, per_scene, spread=25.0)
        xyz = points_inside(rng, boxes, 15)
        pts = torch.tensor(np.c_[xyz, rng.uniform(0, 1, len(xyz))])
        parts.append((pts, torch.tensor(boxes), torch.tensor(rng.integers(0, 3, per_scene))))
    return GTDatabase.from_scenes(parts)


def _overlap_area(a, b):
    return polygon(a).intersection(polygon(b)).area


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), flipped=st.booleans())
def test_sampled_objects_never_overlap(seed, flipped):
    db = _database(seed)
    s = make_sample(seed + 1, m=6)
    if flipped:  # sampling after a global transform: objects keep their original-frame place
        s = rotate(flip(s, "x"), 0.7)
    out = sample_ground_truth(s, db, {0: 8, 1: 8, 2: 8}, torch.Generator().manual_seed(seed))
    boxes = out.boxes.numpy()
    m = s.boxes.shape[0]
    pasted = np.flatnonzero(out.pasted_boxes.numpy())
    assert list(pasted) == list(range(m, len(boxes)))
    for i in pasted:
        for j in range(i):
            assert _overlap_area(boxes[i], boxes[j]) <= 1e-9, (i, j)
    # Scene points inside pasted boxes are gone; pasted points are inside their own boxes.
    kept_scene = out.points[~out.pasted_points]
    assert not bool(points_in_boxes(kept_scene, out.boxes[m:]).any())
    pasted_pts = out.points[out.pasted_points]
    if len(pasted):
        assert bool(points_in_boxes(pasted_pts, out.boxes[m:]).any(dim=1).all())
        # Back in the original frame, a pasted box is its database box.
        inv = out.inverse_transform
        back = out.boxes[m:, :3] @ inv[:3, :3].T + inv[:3, 3]
        db_centres = db.boxes[:, :3]
        dist = (back[:, None] - db_centres[None]).norm(dim=-1)
        assert float(dist.min(dim=1).values.max()) < 1e-9
    assert out.labels.shape[0] == len(boxes)
    assert int(out.pasted_points.sum()) == pasted_pts.shape[0]


def test_sampling_counts_rejections_and_errors():
    db = _database(3, scenes=6)
    s = make_sample(4, m=6)
    out = sample_ground_truth(s, db, {0: 50, 1: 50, 2: 50}, torch.Generator().manual_seed(0))
    n_pasted = int(out.pasted_boxes.sum())
    assert 0 < n_pasted < len(db)  # some pasted, the colliding ones rejected
    labels = out.labels[out.pasted_boxes]
    assert set(labels.tolist()) <= {0, 1, 2}
    none = sample_ground_truth(s, db, {}, torch.Generator().manual_seed(0))
    assert none is s
    with pytest.raises(ValueError, match="columns"):
        sample_ground_truth(
            LidarSample(s.points[:, :3], s.boxes, s.labels), db, {0: 1}, torch.Generator()
        )
