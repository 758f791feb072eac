"""Point-to-image projection: KITTI label boxes through their sequence's calibration reproduce
the labels' own 2D boxes; the nuScenes pose chain against scipy's rotations applied step by
step; the in-image mask; bilinear feature sampling; voxel centres."""

import math

import numpy as np
import pytest

torch = pytest.importorskip(
    "torch", reason="easypoly.detect needs torch (the 'detect' extra): pip install -e '.[detect]'"
)

from scipy.spatial.transform import Rotation  # noqa: E402
from shared_data import KITTI, needs_kitti  # noqa: E402

from easypoly.datasets.kitti.calib import KittiCalibration, read_calib  # noqa: E402
from easypoly.datasets.kitti.files import read_labels  # noqa: E402
from easypoly.datasets.kitti.frames import camera_corners  # noqa: E402
from easypoly.detect import (  # noqa: E402
    kitti_lidar_to_image,
    nuscenes_lidar_to_image,
    pose_matrix,
    project_points,
    quaternion_to_matrix,
    sample_image_features,
    voxel_centers,
)

KITTI_IMAGE = (1242, 375)
#: The classes whose 2D label box is the tight box of the projected 3D box (rigid outlines).
RIGID = ("Car", "Van", "Truck", "Cyclist")


def _rect_to_velo(calib: KittiCalibration, points: np.ndarray) -> np.ndarray:
    """Rectified camera -> LiDAR, by inverting R0_rect and Tr_velo_to_cam (test-side)."""
    ref = np.linalg.solve(calib.R0_rect, points.T).T
    rot, t = calib.Tr_velo_to_cam[:, :3], calib.Tr_velo_to_cam[:, 3]
    return np.linalg.solve(rot, (ref - t).T).T


def _iou(a, b):
    ix = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = ix * iy
    area = lambda r: (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])  # noqa: E731
    return inter / (area(a) + area(b) - inter)


@pytest.mark.kitti
@needs_kitti
def test_kitti_label_boxes_project_onto_their_2d_boxes():
    """Every untruncated, unoccluded object of the 21 training sequences: its 8 corners, taken
    into the LiDAR frame (the test inverts the calibration), projected by
    ``project_points(kitti_lidar_to_image(calib))``; their enclosing rectangle, clipped to the
    image as the labels are, against the label's 2D box. Measured here (22,213 objects; all 8
    corners on the image for 92.1 %): rigid classes (Car, Van, Truck, Cyclist; 14,335) have
    IoU > 0.9 for 99.98 % (IoU > 0.95 for 99.8 %, min 0.851, median 0.976), the worst of the
    four edges off by 0.60 px (median) and 2.4 px (95th percentile). Pedestrians' 2D boxes are
    drawn tight around the person, narrower than the 3D box's footprint: their top and bottom
    edges are within 2 px for 97.3 %, and the projection contains the label's width (2 px
    slack) for 92.9 %."""
    ious, errs, types, bottoms, forward, on_image = [], [], [], [], [], []
    for path in sorted((KITTI / "label_02").glob("*.txt")):
        labels = read_labels(path)
        calib = read_calib(KITTI / "calib" / path.name)
        sel = np.flatnonzero(
            (labels.obj_type != "DontCare") & (labels.truncated == 0) & (labels.occluded == 0)
        )
        obj = labels.take(sel)
        corners = camera_corners(obj.location, obj.dimensions, obj.rotation_y).reshape(-1, 3)
        velo = _rect_to_velo(calib, corners)
        proj = project_points(torch.tensor(velo), kitti_lidar_to_image(calib), KITTI_IMAGE)
        assert bool((proj.depth > 0.1).all())  # every corner in front of the camera
        on_image.append(proj.mask.numpy().reshape(-1, 8).all(1))
        uv = proj.uv.numpy().reshape(-1, 8, 2)
        box = np.concatenate([uv.min(1), uv.max(1)], axis=1)
        box[:, [0, 2]] = box[:, [0, 2]].clip(0, KITTI_IMAGE[0] - 1)  # as the labels are clipped
        box[:, [1, 3]] = box[:, [1, 3]].clip(0, KITTI_IMAGE[1] - 1)
        ious.append(_iou(box, obj.bbox))
        errs.append(box - obj.bbox)
        types.append(obj.obj_type)
        v = velo.reshape(-1, 8, 3)
        bottoms.append(v[:, :4, 2].mean(1))
        forward.append(v[:, :, 0].min(1))
    ious, errs, types = np.concatenate(ious), np.concatenate(errs), np.concatenate(types)
    assert len(ious) > 20_000
    on_image = np.concatenate(on_image)
    print(f"{len(ious)} objects, all 8 corners on the image for {on_image.mean():.3f}")
    assert on_image.mean() > 0.9
    rigid = np.isin(types, RIGID)
    r_iou, r_err = ious[rigid], np.abs(errs[rigid]).max(1)  # worst of the 4 edges, px
    print(
        f"rigid {rigid.sum()}: IoU > 0.9 {np.mean(r_iou > 0.9):.5f}, > 0.95 "
        f"{np.mean(r_iou > 0.95):.4f}, min {r_iou.min():.3f}, median {np.median(r_iou):.4f}; "
        f"worst edge median {np.median(r_err):.2f} px, 95th pct {np.percentile(r_err, 95):.2f}"
    )
    assert np.mean(r_iou > 0.9) >= 0.999
    assert np.mean(r_iou > 0.95) >= 0.99
    assert np.median(r_err) < 1.0 and np.percentile(r_err, 95) < 3.0
    ped = types == "Pedestrian"
    vertical = np.mean((np.abs(errs[ped][:, [1, 3]]) <= 2).all(1))
    contains = np.mean((errs[ped][:, 0] <= 2) & (errs[ped][:, 2] >= -2))
    print(f"pedestrians {ped.sum()}: vertical edges <= 2 px {vertical:.3f}, contain {contains:.3f}")
    assert vertical >= 0.95 and contains >= 0.9
    # The LiDAR-frame boxes are where a roof-mounted LiDAR sees them: in front (x > 0), their
    # bottoms about the sensor's height (1.73 m) below it.
    assert np.concatenate(forward).min() > 0
    assert -1.9 < np.median(np.concatenate(bottoms)) < -1.3


def _record(rng, intrinsic=False):
    q = rng.normal(size=4)
    out = {
        "rotation": (q / np.linalg.norm(q)).tolist(),
        "translation": rng.normal(0, 5, 3).tolist(),
    }
    if intrinsic:
        out["camera_intrinsic"] = [[1266.4, 0.0, 816.3], [0.0, 1266.4, 491.5], [0.0, 0.0, 1.0]]
    return out


def _apply(record, pts, inverse=False):
    """Apply a pose record with scipy (quaternion w, x, y, z -> scipy's x, y, z, w)."""
    w, x, y, z = record["rotation"]
    rot = Rotation.from_quat([x, y, z, w])
    t = np.asarray(record["translation"])
    return rot.inv().apply(pts - t) if inverse else rot.apply(pts) + t


def test_nuscenes_chain_equals_the_steps_applied_one_by_one():
    rng = np.random.default_rng(0)
    lidar_cs, lidar_ego, cam_ego, cam_cs = (
        _record(rng),
        _record(rng),
        _record(rng),
        _record(rng, True),
    )
    pts = rng.normal(0, 20, (500, 3))
    cam = _apply(cam_cs, _apply(cam_ego, _apply(lidar_ego, _apply(lidar_cs, pts)), True), True)
    k = np.asarray(cam_cs["camera_intrinsic"])
    uvw = cam @ k.T
    matrix = nuscenes_lidar_to_image(lidar_cs, lidar_ego, cam_ego, cam_cs)
    proj = project_points(torch.tensor(pts), matrix, (1600, 900), min_depth=0.1)
    np.testing.assert_allclose(proj.depth.numpy(), cam[:, 2], atol=1e-9)
    front = cam[:, 2] > 0.1
    np.testing.assert_allclose(proj.uv.numpy()[front], uvw[front, :2] / uvw[front, 2:], atol=1e-6)
    on_image = front & (uvw[:, 0] / uvw[:, 2] >= -0.5) & (uvw[:, 0] / uvw[:, 2] < 1599.5)
    on_image &= (uvw[:, 1] / uvw[:, 2] >= -0.5) & (uvw[:, 1] / uvw[:, 2] < 899.5)
    np.testing.assert_array_equal(proj.mask.numpy(), on_image)
    assert 0 < on_image.sum() < len(pts)
    # quaternion_to_matrix and pose_matrix against scipy.
    q = rng.normal(size=(20, 4))
    x, y, z, w = q[:, 1], q[:, 2], q[:, 3], q[:, 0]
    want = Rotation.from_quat(np.c_[x, y, z, w]).as_matrix()
    np.testing.assert_allclose(quaternion_to_matrix(torch.tensor(q)).numpy(), want, atol=1e-12)
    pose = pose_matrix(lidar_cs["rotation"], lidar_cs["translation"]).numpy()
    np.testing.assert_allclose(pts @ pose[:3, :3].T + pose[:3, 3], _apply(lidar_cs, pts), atol=1e-9)


def test_mask_depth_and_half_pixel_bounds():
    p = torch.tensor([[128.0, 0, 0, 0], [0, 128, 0, 0], [0, 0, 1, 0]], dtype=torch.float64)
    # Camera looking along +z: (x, y, z) -> (128 x / z, 128 y / z); a 512 x 300 image covers
    # -0.5 <= u < 511.5 (pixel centres at integers).
    pts = torch.tensor(
        [
            [0.0, 0, 5],
            [0.0, 0, -5],
            [0.0, 0, 0.05],
            [-0.5 / 128, 0, 1],
            [-0.51 / 128, 0, 1],
            [511.5 / 128, 0, 1],
            [511.0 / 128, 0, 1],
            [0, -0.5 / 128, 1],
            [0, 299.5 / 128, 1],
        ],
        dtype=torch.float64,
    )
    proj = project_points(pts, p, (512, 300))
    assert proj.mask.tolist() == [True, False, False, True, False, False, True, True, False]
    assert bool(torch.isfinite(proj.uv).all())
    assert project_points(pts, p).mask.tolist() == [True, False, False] + [True] * 6
    # Several cameras at once, per-camera image sizes.
    two = project_points(pts, torch.stack([p, p]), torch.tensor([[512, 300], [513, 300]]))
    assert two.uv.shape == (2, 9, 2)
    assert not two.mask[0, 5] and two.mask[1, 5]


def test_bilinear_feature_sampling_at_pixels():
    torch.manual_seed(0)
    feat = torch.randn(2, 3, 6, 8, dtype=torch.float64)  # K=2 maps, C=3, H=6, W=8
    uv = torch.tensor(
        [[[0.0, 0.0], [7.0, 5.0], [3.0, 2.0], [3.5, 2.0], [3.0, 2.5]]] * 2, dtype=torch.float64
    )
    out = sample_image_features(feat, uv, (8, 6))
    assert out.shape == (2, 5, 3)
    torch.testing.assert_close(out[:, 0], feat[:, :, 0, 0])  # pixel centres are exact
    torch.testing.assert_close(out[:, 1], feat[:, :, 5, 7])
    torch.testing.assert_close(out[:, 2], feat[:, :, 2, 3])
    torch.testing.assert_close(out[:, 3], (feat[:, :, 2, 3] + feat[:, :, 2, 4]) / 2)
    torch.testing.assert_close(out[:, 4], (feat[:, :, 2, 3] + feat[:, :, 3, 3]) / 2)
    mask = torch.tensor([[True, False, True, True, True]] * 2)
    assert float(sample_image_features(feat, uv, (8, 6), mask)[:, 1].abs().max()) == 0.0
    # A stride-4 map of a 32 x 24 image: image pixel u sits at map pixel (u + 0.5) / 4 - 0.5.
    u, v = 13.0, 9.0
    fu, fv = (u + 0.5) / 4 - 0.5, (v + 0.5) / 4 - 0.5  # 2.875, 1.875
    x0, y0, ax, ay = int(fu), int(fv), fu - int(fu), fv - int(fv)
    m = feat[0]
    want = (
        (1 - ax) * (1 - ay) * m[:, y0, x0]
        + ax * (1 - ay) * m[:, y0, x0 + 1]
        + (1 - ax) * ay * m[:, y0 + 1, x0]
        + ax * ay * m[:, y0 + 1, x0 + 1]
    )
    got = sample_image_features(m, torch.tensor([[u, v]], dtype=torch.float64), (32, 24))
    torch.testing.assert_close(got[0], want)


def test_voxel_centres_to_pixels():
    coords_zyx = torch.tensor([[0, 0, 0], [2, 10, 40], [1, 5, 3]])
    size, origin = (0.1, 0.1, 0.2), (0.0, -40.0, -3.0)
    centres = voxel_centers(coords_zyx, size, origin, dtype=torch.float64)
    want = torch.tensor(
        [[0.05, -39.95, -2.9], [4.05, -38.95, -2.5], [0.35, -39.45, -2.7]], dtype=torch.float64
    )
    torch.testing.assert_close(centres, want)
    xyz = voxel_centers(coords_zyx.flip(-1), size, origin, order="xyz", dtype=torch.float64)
    torch.testing.assert_close(xyz, centres)
    assert voxel_centers(coords_zyx, size, origin).dtype == torch.get_default_dtype()
    calib = KittiCalibration(
        np.array([[700.0, 0, 600, 0], [0, 700, 180, 0], [0, 0, 1, 0]]),
        np.eye(3),
        np.array([[0.0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0]]),  # x fwd, y left, z up -> camera
    )
    pts = torch.tensor([[10.0, 0, 0], [10.0, 1.0, 0.5]], dtype=torch.float64)
    proj = project_points(pts, kitti_lidar_to_image(calib))
    torch.testing.assert_close(proj.uv[0], torch.tensor([600.0, 180.0], dtype=torch.float64))
    torch.testing.assert_close(proj.uv[1], torch.tensor([530.0, 145.0], dtype=torch.float64))
    assert math.isclose(float(proj.depth[1]), 10.0)


def test_kitti_matrix_is_the_composition_of_the_calibration(tmp_path):
    """Against the reader's own two steps (velo_to_rect, project_rect), on a made-up file."""
    axes = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])  # x fwd, y left, z up -> camera
    rot = Rotation.from_euler("xyz", [0.8, -0.5, 0.3], degrees=True).as_matrix() @ axes
    tr = np.c_[rot, [0.01, -0.07, -0.3]]
    r0 = Rotation.from_euler("xyz", [0.2, -0.4, 0.6], degrees=True).as_matrix()
    p2 = np.array([[710.0, 0, 601.0, 45.0], [0, 710.0, 175.0, 0.2], [0, 0, 1, 0.003]])
    text = "\n".join(
        f"{key}: " + " ".join(f"{v:.12e}" for v in np.ravel(value))
        for key, value in (("P2", p2), ("R0_rect", r0), ("Tr_velo_to_cam", tr))
    )
    (tmp_path / "calib.txt").write_text(text + "\n")
    calib = read_calib(tmp_path / "calib.txt")
    m = kitti_lidar_to_image(calib).numpy()
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(5, 40, 50), rng.uniform(-10, 10, 50), rng.uniform(-2, 1, 50)]
    want = calib.project_rect(calib.velo_to_rect(pts))
    got = project_points(torch.tensor(pts), torch.tensor(m)).uv.numpy()
    np.testing.assert_allclose(got, want, atol=1e-9)
