"""Point-to-image projection for camera-LiDAR fusion: points / voxels to pixels, features.

Calibration matrices (KITTI, nuScenes), LiDAR points / voxel centres to pixels with the
in-image mask, and bilinear sampling of image features at those pixels.

A projection is a (3, 4) matrix ``M`` (or (K, 3, 4) for K cameras) from homogeneous LiDAR
coordinates (m) to homogeneous pixels: ``(u w, v w, w) = M (x, y, z, 1)``; ``w`` is the depth
along the camera's optical axis (m). Pixel convention: ``(0, 0)`` is the centre of the top-left
pixel (KITTI, OpenCV, nuScenes), so an image of width W covers ``-0.5 <= u < W - 0.5``.

Augmented samples (:mod:`easypoly.detect.augment`) keep the transform T from the original
LiDAR frame to the augmented one; pass it as ``transform`` and points are mapped back by
``T^-1`` before projecting, so they land on the (unaugmented) image where they were seen.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = [
    "Projection",
    "kitti_lidar_to_image",
    "nuscenes_lidar_to_image",
    "pose_matrix",
    "project_points",
    "quaternion_to_matrix",
    "sample_image_features",
    "voxel_centers",
]


def _tensor(value, dtype=torch.float64, device=None) -> Tensor:
    if isinstance(value, Tensor):
        return value.to(dtype=dtype, device=device if device is not None else value.device)
    return torch.as_tensor(np.asarray(value, dtype=np.float64), dtype=dtype, device=device)


def _homogeneous(matrix: Tensor) -> Tensor:
    """(3, 3) or (3, 4) -> (4, 4) with the last row 0 0 0 1."""
    out = torch.eye(4, dtype=matrix.dtype, device=matrix.device)
    out[: matrix.shape[0], : matrix.shape[1]] = matrix
    return out


def kitti_lidar_to_image(calib, dtype=torch.float64, device=None) -> Tensor:
    """(3, 4) LiDAR -> left colour image projection ``P2 R0_rect Tr_velo_to_cam`` of a
    :class:`easypoly.datasets.kitti.calib.KittiCalibration` (from ``read_calib``)."""
    p2 = _tensor(calib.P2, torch.float64)
    r0 = _homogeneous(_tensor(calib.R0_rect, torch.float64))
    tr = _homogeneous(_tensor(calib.Tr_velo_to_cam, torch.float64))
    return (p2 @ r0 @ tr).to(dtype=dtype, device=device)


def quaternion_to_matrix(q: Tensor | Sequence[float]) -> Tensor:
    """(..., 4) quaternions ``w, x, y, z`` (normalised here) -> (..., 3, 3) rotation matrices."""
    q = _tensor(q) if not isinstance(q, Tensor) else q
    q = q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)


def pose_matrix(rotation, translation, dtype=torch.float64, device=None) -> Tensor:
    """(4, 4) rigid transform child -> parent from a quaternion ``w, x, y, z`` and a (3,)
    translation (the nuScenes ``calibrated_sensor`` / ``ego_pose`` convention)."""
    out = torch.eye(4, dtype=torch.float64)
    out[:3, :3] = quaternion_to_matrix(_tensor(rotation))
    out[:3, 3] = _tensor(translation)
    return out.to(dtype=dtype, device=device)


def nuscenes_lidar_to_image(
    lidar_calibration: Mapping,
    lidar_ego_pose: Mapping,
    camera_ego_pose: Mapping,
    camera_calibration: Mapping,
    dtype=torch.float64,
    device=None,
) -> Tensor:
    """(3, 4) projection of a nuScenes LiDAR sweep into a camera image.

    The records are those of the nuScenes tables (``rotation`` w, x, y, z; ``translation``;
    the camera's ``camera_intrinsic`` 3 x 3): LiDAR -> ego at the sweep's time
    (``lidar_calibration``) -> global (``lidar_ego_pose``) -> ego at the image's time
    (``camera_ego_pose``, inverted) -> camera (``camera_calibration``, inverted) -> pixels.
    """
    lidar_to_ego = pose_matrix(lidar_calibration["rotation"], lidar_calibration["translation"])
    ego_to_global = pose_matrix(lidar_ego_pose["rotation"], lidar_ego_pose["translation"])
    cam_ego = pose_matrix(camera_ego_pose["rotation"], camera_ego_pose["translation"])
    cam = pose_matrix(camera_calibration["rotation"], camera_calibration["translation"])
    intrinsic = _tensor(camera_calibration["camera_intrinsic"])
    if intrinsic.shape != (3, 3):
        raise ValueError(f"camera_intrinsic must be 3 x 3, got {tuple(intrinsic.shape)}")
    lidar_to_cam = torch.linalg.inv(cam) @ torch.linalg.inv(cam_ego) @ ego_to_global @ lidar_to_ego
    return (intrinsic @ lidar_to_cam[:3]).to(dtype=dtype, device=device)


@dataclass(frozen=True)
class Projection:
    """``uv`` (..., N, 2) pixels (u right, v down); ``depth`` (..., N) m along the optical axis;
    ``mask`` (..., N) bool: in front of the camera (depth > ``min_depth``) and on the image."""

    uv: Tensor
    depth: Tensor
    mask: Tensor


def project_points(
    points: Tensor,
    lidar_to_image: Tensor,
    image_size: tuple[int, int] | Tensor | None = None,
    transform: Tensor | None = None,
    min_depth: float = 0.1,
) -> Projection:
    """Project (N, 3+) points (x, y, z first, m) through (3, 4) or (K, 3, 4) projections.

    ``image_size``: ``(width, height)`` in pixels (or a (K, 2) tensor, per camera); ``None``
    masks by depth only. ``transform``: (4, 4) augmentation transform (original LiDAR frame ->
    the points' frame); the points are mapped back by its inverse first. Outputs are (N, ...)
    for one projection and (K, N, ...) for K; ``uv`` is finite everywhere (points behind the
    camera get a depth clamped to ``min_depth`` for it) but only meaningful where ``mask``.
    """
    if points.shape[-1] < 3:
        raise ValueError(f"points must have >= 3 columns (x, y, z), got {tuple(points.shape)}")
    m = lidar_to_image.to(points.dtype)
    if m.shape[-2:] != (3, 4):
        raise ValueError(f"lidar_to_image must be (3, 4) or (K, 3, 4), got {tuple(m.shape)}")
    if transform is not None:
        m = m @ torch.linalg.inv(transform.to(points.dtype))
    xyz1 = torch.cat([points[..., :3], torch.ones_like(points[..., :1])], dim=-1)  # (N, 4)
    uvw = torch.einsum("...ij,nj->...ni", m, xyz1)  # (N, 3) or (K, N, 3)
    depth = uvw[..., 2]
    front = depth > min_depth
    uv = uvw[..., :2] / torch.where(front, depth, torch.full_like(depth, min_depth))[..., None]
    mask = front
    if image_size is not None:
        size = torch.as_tensor(image_size, dtype=points.dtype, device=points.device)
        if size.dim() == 2:  # (K, 2): per camera
            size = size[:, None, :]
        mask = mask & (uv >= -0.5).all(-1) & (uv < size - 0.5).all(-1)
    return Projection(uv, depth, mask)


def voxel_centers(
    coords: Tensor,
    voxel_size: Sequence[float] | Tensor,
    origin: Sequence[float] | Tensor,
    order: str = "zyx",
    dtype: torch.dtype | None = None,
) -> Tensor:
    """(N, 3) integer voxel indices -> (N, 3) centres x, y, z (m): ``origin + (i + 0.5) size``.

    ``order``: the index layout, ``"zyx"`` (spconv / mmdetection3d / OpenPCDet) or ``"xyz"``;
    ``voxel_size`` and ``origin`` (the point-cloud range's minimum corner) are x, y, z;
    ``dtype``: of the result (default: torch's default floating type).
    """
    if order not in ("zyx", "xyz"):
        raise ValueError(f"order must be 'zyx' or 'xyz', got {order!r}")
    dtype = dtype or torch.get_default_dtype()
    idx = coords.to(dtype)
    if order == "zyx":
        idx = idx.flip(-1)
    size = torch.as_tensor(voxel_size, dtype=dtype, device=coords.device)
    lo = torch.as_tensor(origin, dtype=dtype, device=coords.device)
    return lo + (idx + 0.5) * size


def sample_image_features(
    features: Tensor,
    uv: Tensor,
    image_size: tuple[int, int],
    mask: Tensor | None = None,
    mode: str = "bilinear",
    padding_mode: str = "zeros",
) -> Tensor:
    """Image features at pixels: (K, C, Hf, Wf) maps, (K, N, 2) pixels -> (K, N, C).

    The map may be strided (an image backbone's output): its footprint is taken to be the
    whole ``image_size = (width, height)`` image, so pixel u falls at the normalised
    coordinate ``(u + 0.5) / width * 2 - 1`` (``grid_sample`` with ``align_corners=False``);
    at stride 1 a pixel centre returns that pixel's feature exactly. Where ``mask`` (K, N) is
    false the features are zero. Unbatched (C, Hf, Wf) and (N, 2) give (N, C).
    """
    unbatched = features.dim() == 3
    if unbatched:
        features, uv = features[None], uv[None]
        mask = None if mask is None else mask[None]
    width, height = image_size
    scale = torch.tensor([2.0 / width, 2.0 / height], dtype=uv.dtype, device=uv.device)
    grid = ((uv + 0.5) * scale - 1.0).to(features.dtype)[:, None]  # (K, 1, N, 2)
    out = F.grid_sample(features, grid, mode=mode, padding_mode=padding_mode, align_corners=False)
    out = out[:, :, 0].transpose(1, 2)  # (K, N, C)
    if mask is not None:
        out = out * mask[..., None].to(out.dtype)
    return out[0] if unbatched else out
