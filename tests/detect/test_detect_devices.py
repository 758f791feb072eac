"""Every entry point on every available device (CPU always; CUDA where present) gives the CPU
float64 result: the code is device-agnostic."""

import math

import numpy as np
import pytest

torch = pytest.importorskip(
    "torch", reason="easypoly.detect needs torch (the 'detect' extra): pip install -e '.[detect]'"
)

from easypoly.datasets.kitti.calib import KittiCalibration  # noqa: E402
from easypoly.detect import (  # noqa: E402
    GlobalAugmentation,
    GTDatabase,
    LidarSample,
    ciou_loss,
    hierarchical_nms,
    iou_bev,
    kitti_lidar_to_image,
    project_points,
    quality_focal_loss,
    sample_ground_truth,
    sample_image_features,
)

DEVICES = [
    "cpu",
    pytest.param(
        "cuda",
        marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device here"),
    ),
]


def _boxes(n, seed):
    g = torch.Generator().manual_seed(seed)
    b = torch.rand(n, 9, generator=g, dtype=torch.float64)
    b[:, :2] = b[:, :2] * 20 - 10
    b[:, 3:6] = b[:, 3:6] * 3 + 0.5
    b[:, 6] = b[:, 6] * 2 * math.pi - math.pi
    return b


@pytest.mark.parametrize("device", DEVICES)
def test_entry_points_run_on_the_device_and_agree_with_the_cpu(device):
    boxes = _boxes(60, 0)
    scores = torch.rand(60, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    labels = torch.arange(60) % 3
    on = {"device": device}
    ref = hierarchical_nms(boxes[None], scores[None], labels[None], [1.0, 0.5, 2.0])
    got = hierarchical_nms(
        boxes[None].to(**on), scores[None].to(**on), labels[None].to(**on), [1.0, 0.5, 2.0]
    )
    assert torch.equal(got.keep.cpu(), ref.keep)
    torch.testing.assert_close(iou_bev(boxes.to(**on), boxes.to(**on)).cpu(), iou_bev(boxes, boxes))
    pred = boxes[:20].clone().to(**on).requires_grad_()
    loss = ciou_loss(pred, boxes[20:40].to(**on))
    loss.backward()
    torch.testing.assert_close(loss.detach().cpu(), ciou_loss(boxes[:20], boxes[20:40]))
    assert pred.grad.device.type == device
    logits = torch.randn(10, 3, dtype=torch.float64)
    target = torch.rand(10, 3, dtype=torch.float64)
    torch.testing.assert_close(
        quality_focal_loss(logits.to(**on), target.to(**on)).cpu(),
        quality_focal_loss(logits, target),
    )
    calib = KittiCalibration(
        np.array([[700.0, 0, 600, 0], [0, 700, 180, 0], [0, 0, 1, 0]]),
        np.eye(3),
        np.array([[0.0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0]]),
    )
    pts = torch.cat(
        [boxes[:, :3] + torch.tensor([20.0, 0, 0], dtype=torch.float64), boxes[:, :1]], 1
    )
    sample = LidarSample(pts, boxes[:10], labels[:10], kitti_lidar_to_image(calib))
    sample_d = LidarSample(
        pts.to(**on), boxes[:10].to(**on), labels[:10].to(**on), kitti_lidar_to_image(calib, **on)
    )
    aug = GlobalAugmentation()
    a = aug(sample, torch.Generator().manual_seed(3))
    ad = aug(sample_d, torch.Generator().manual_seed(3))
    torch.testing.assert_close(ad.points.cpu(), a.points)
    proj = project_points(ad.points, ad.lidar_to_image, (1242, 375), transform=ad.transform)
    want = project_points(a.points, a.lidar_to_image, (1242, 375), transform=a.transform)
    assert torch.equal(proj.mask.cpu(), want.mask)
    feats = torch.randn(1, 4, 94, 311, dtype=torch.float64)
    torch.testing.assert_close(
        sample_image_features(feats.to(**on), proj.uv[None], (1242, 375), proj.mask[None]).cpu(),
        sample_image_features(feats, want.uv[None], (1242, 375), want.mask[None]),
    )
    db = GTDatabase.from_scenes([(pts, boxes[10:30], labels[10:30])])
    db_d = GTDatabase.from_scenes([(pts.to(**on), boxes[10:30].to(**on), labels[10:30].to(**on))])
    out = sample_ground_truth(a, db, {0: 5, 1: 5}, torch.Generator().manual_seed(4))
    out_d = sample_ground_truth(ad, db_d, {0: 5, 1: 5}, torch.Generator().manual_seed(4))
    torch.testing.assert_close(out_d.boxes.cpu(), out.boxes)
    assert out_d.points.device.type == device
