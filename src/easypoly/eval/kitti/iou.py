"""3D IoU of KITTI camera boxes: BEV polygon intersection times vertical overlap."""

from __future__ import annotations

import numpy as np


def _bev_corners(location: np.ndarray, dimensions: np.ndarray, ry: np.ndarray) -> np.ndarray:
    """(N, 4, 2) BEV corners (camera x, z) of bottom-centred camera boxes."""
    h, w, l = dimensions.T
    c, s = np.cos(ry), np.sin(ry)
    sx = np.array([0.5, 0.5, -0.5, -0.5])[None, :] * l[:, None]
    sz = np.array([0.5, -0.5, -0.5, 0.5])[None, :] * w[:, None]
    x = c[:, None] * sx + s[:, None] * sz + location[:, 0:1]
    z = -s[:, None] * sx + c[:, None] * sz + location[:, 2:3]
    return np.stack([x, z], axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _inside(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(P, K) whether each of K points lies in (or on) the convex quad ``poly`` (P, 4, 2)."""
    edge = np.roll(poly, -1, axis=1) - poly  # (P, 4, 2)
    rel = points[:, :, None, :] - poly[:, None, :, :]  # (P, K, 4, 2)
    cr = _cross(edge[:, None], rel)  # (P, K, 4)
    tol = 1e-9 * np.maximum(1.0, np.abs(cr).max(axis=(1, 2), keepdims=True))
    return np.all(cr >= -tol, axis=2) | np.all(cr <= tol, axis=2)


def bev_intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P,) intersection areas of pairs of convex quads ``a``, ``b`` (P, 4, 2)."""
    p = a.shape[0]
    if p == 0:
        return np.zeros(0)
    ra = np.roll(a, -1, axis=1) - a  # edges of a (P, 4, 2)
    rb = np.roll(b, -1, axis=1) - b
    qp = b[:, None, :, :] - a[:, :, None, :]  # (P, 4a, 4b, 2)
    denom = _cross(ra[:, :, None, :], rb[:, None, :, :])  # (P, 4, 4)
    # (Nearly) parallel edges add no crossing; overlapping collinear edges are covered by the
    # vertex-inside tests.
    scale = np.linalg.norm(ra, axis=2)[:, :, None] * np.linalg.norm(rb, axis=2)[:, None, :]
    crossing = np.abs(denom) > 1e-9 * scale
    safe = np.where(crossing, denom, 1.0)
    t = _cross(qp, rb[:, None, :, :]) / safe
    u = _cross(qp, ra[:, :, None, :]) / safe
    hit = crossing & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    cross_pts = a[:, :, None, :] + t[..., None] * ra[:, :, None, :]
    pts = np.concatenate([a, b, cross_pts.reshape(p, 16, 2)], axis=1)  # (P, 24, 2)
    ok = np.concatenate([_inside(a, b), _inside(b, a), hit.reshape(p, 16)], axis=1)
    count = ok.sum(1)
    centre = (pts * ok[..., None]).sum(1) / np.maximum(count, 1)[:, None]
    rel = pts - centre[:, None, :]
    angle = np.where(ok, np.arctan2(rel[..., 1], rel[..., 0]), np.inf)
    order = np.argsort(angle, axis=1)
    rel = np.take_along_axis(rel, order[..., None], axis=1)
    ok = np.take_along_axis(ok, order, axis=1)
    rel = np.where(ok[..., None], rel, rel[:, :1, :])
    area = 0.5 * np.abs(_cross(rel, np.roll(rel, -1, axis=1)).sum(1))
    return np.where(count >= 3, area, 0.0)


def iou_3d_camera(
    loc_a: np.ndarray, dim_a: np.ndarray, ry_a: np.ndarray,
    loc_b: np.ndarray, dim_b: np.ndarray, ry_b: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """(P,) 3D IoU of paired camera boxes (bottom centres (P,3), ``h w l`` (P,3), ry (P,))."""
    inter_bev = bev_intersection(_bev_corners(loc_a, dim_a, ry_a), _bev_corners(loc_b, dim_b, ry_b))
    y_low = np.minimum(loc_a[:, 1], loc_b[:, 1])
    y_high = np.maximum(loc_a[:, 1] - dim_a[:, 0], loc_b[:, 1] - dim_b[:, 0])
    inter = inter_bev * np.maximum(0.0, y_low - y_high)
    vol = np.prod(dim_a, axis=1) + np.prod(dim_b, axis=1) - inter
    return inter / vol


__all__ = ["bev_intersection", "iou_3d_camera"]
