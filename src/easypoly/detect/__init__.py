"""CNMSMM detection toolkit (torch): hierarchical NMS, CIoU / QFL losses, augmentation, projection.

The parts a camera-LiDAR detector's training and inference loop plugs in (the paper's CNMSMM),
device-agnostic torch (CPU or CUDA: every function works on the device of its inputs). Needs
the optional extra ``detect`` (``pip install -e ".[detect]"``); the tracker never imports it.

Boxes are ``(..., 7)`` rows ``x, y, z, w, l, h, yaw`` (metres, radians; ``z`` the centre, the
length ``l`` along the heading ``yaw``, counter-clockwise about +z from +x), the tracker's box7
layout, optionally followed by ``vx, vy`` (m/s) where a function says so.
"""

try:
    import torch  # noqa: F401
except ImportError:  # pragma: no cover - exercised only where torch is absent
    raise ImportError(
        "easypoly.detect needs torch: install the 'detect' extra (pip install -e \".[detect]\")"
    ) from None

from easypoly.detect.augment import (
    GlobalAugmentation,
    GTDatabase,
    LidarSample,
    double_flip_views,
    flip,
    rotate,
    sample_ground_truth,
    scale,
    transform_sample,
    translate,
)
from easypoly.detect.geometry import (
    bev_overlap,
    corners_3d,
    corners_bev,
    iou_3d,
    iou_3d_aligned,
    iou_bev,
    iou_bev_aligned,
    points_in_boxes,
)
from easypoly.detect.losses import (
    CIoULoss,
    QualityFocalLoss,
    ciou_loss,
    quality_focal_loss,
    weight_reduce_loss,
)
from easypoly.detect.nms import (
    NMSResult,
    circle_nms,
    greedy_nms,
    hierarchical_nms,
    soft_nms,
)
from easypoly.detect.projection import (
    Projection,
    kitti_lidar_to_image,
    nuscenes_lidar_to_image,
    pose_matrix,
    project_points,
    quaternion_to_matrix,
    sample_image_features,
    voxel_centers,
)

__all__ = [
    "CIoULoss",
    "GTDatabase",
    "GlobalAugmentation",
    "LidarSample",
    "NMSResult",
    "Projection",
    "QualityFocalLoss",
    "bev_overlap",
    "ciou_loss",
    "circle_nms",
    "corners_3d",
    "corners_bev",
    "double_flip_views",
    "flip",
    "greedy_nms",
    "hierarchical_nms",
    "iou_3d",
    "iou_3d_aligned",
    "iou_bev",
    "iou_bev_aligned",
    "kitti_lidar_to_image",
    "nuscenes_lidar_to_image",
    "points_in_boxes",
    "pose_matrix",
    "project_points",
    "quality_focal_loss",
    "quaternion_to_matrix",
    "rotate",
    "sample_ground_truth",
    "sample_image_features",
    "scale",
    "soft_nms",
    "transform_sample",
    "translate",
    "voxel_centers",
    "weight_reduce_loss",
]
