"""Rotated box geometry in torch: corners, exact BEV overlap by polygon clipping, BEV / 3D IoU.

Boxes are ``(..., 7+)`` rows ``x, y, z, w, l, h, yaw`` (m, rad; ``z`` the centre, ``l`` along
the heading, ``w`` across it); columns after the 7th are ignored. Everything is vectorised over
pairs, differentiable (autograd runs through the clipping) and runs on the inputs' device.

The overlap of two rotated rectangles is found by Sutherland-Hodgman clipping: the first box's
4 corners are clipped by the 4 half-planes of the second (each clip adds at most one vertex to
a convex polygon, so 8 slots hold every intermediate polygon); the area is the shoelace sum.
Clipping runs in coordinates centred on the first box, and each half-plane is pushed outwards
by a few units in the last place of the pair's coordinates, so that identical boxes, shared
edges and duplicate corners (frequent in NMS inputs) are never decided by rounding: identical
boxes give IoU 1 up to rounding (1e-15 in float64, 1e-6 in float32); boxes that only touch give
an overlap of that push times the shared edge (about 1e-14 m^2 in float64, 1e-5 m^2 in
float32), not zero.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "bev_overlap",
    "corners_3d",
    "corners_bev",
    "iou_3d",
    "iou_3d_aligned",
    "iou_bev",
    "iou_bev_aligned",
    "points_in_boxes",
]

# Corner signs (along the length, across it): counter-clockwise from front-left.
_SIGNS = ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))
_SLOTS = 8  # vertex slots of the clipped polygon (4 corners + at most 1 per clipping edge)


def _check(boxes: Tensor, name: str) -> Tensor:
    if not isinstance(boxes, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(boxes).__name__}")
    if boxes.shape[-1] < 7:
        raise ValueError(
            f"{name} must have >= 7 columns (x, y, z, w, l, h, yaw), got {boxes.shape}"
        )
    if not boxes.is_floating_point():
        raise TypeError(f"{name} must be a floating-point tensor, got {boxes.dtype}")
    return boxes


def _offsets_bev(boxes: Tensor) -> Tensor:
    """(..., 4, 2) corner offsets from the box centre, counter-clockwise from front-left."""
    signs = torch.tensor(_SIGNS, dtype=boxes.dtype, device=boxes.device)  # (4, 2)
    c, s = torch.cos(boxes[..., 6:7]), torch.sin(boxes[..., 6:7])  # (..., 1)
    dl = 0.5 * boxes[..., 4:5] * signs[:, 0]  # (..., 4) along the heading
    dw = 0.5 * boxes[..., 3:4] * signs[:, 1]  # (..., 4) across it
    return torch.stack([c * dl - s * dw, s * dl + c * dw], dim=-1)


def corners_bev(boxes: Tensor) -> Tensor:
    """(..., 7+) boxes -> (..., 4, 2) BEV corners x, y (m), counter-clockwise from front-left."""
    boxes = _check(boxes, "boxes")
    return _offsets_bev(boxes) + boxes[..., None, :2]


def corners_3d(boxes: Tensor) -> Tensor:
    """(..., 7+) boxes -> (..., 8, 3) corners: the 4 BEV corners at the bottom, then on top."""
    bev = corners_bev(boxes)
    z = boxes[..., 2:3]
    half = 0.5 * boxes[..., 5:6]
    bottom = torch.cat([bev, (z - half)[..., None].expand(*bev.shape[:-1], 1)], dim=-1)
    top = torch.cat([bev, (z + half)[..., None].expand(*bev.shape[:-1], 1)], dim=-1)
    return torch.cat([bottom, top], dim=-2)


def _clip_area(subject: Tensor, clip: Tensor) -> Tensor:
    """Areas (P,) of the intersections of convex counter-clockwise quads (P, 4, 2) and (P, 4, 2)."""
    n = subject.shape[0]
    dtype, device = subject.dtype, subject.device
    slots = torch.arange(_SLOTS, device=device)
    poly = torch.cat([subject, subject.new_zeros(n, _SLOTS - 4, 2)], dim=1)  # (P, 8, 2)
    count = torch.full((n,), 4, device=device, dtype=torch.long)
    scale = 1.0 + torch.maximum(subject.abs().amax(dim=(1, 2)), clip.abs().amax(dim=(1, 2)))
    slack = 16.0 * torch.finfo(dtype).eps * scale  # (P,) metres the half-planes are pushed out
    for e in range(4):
        a, b = clip[:, e], clip[:, (e + 1) % 4]  # (P, 2)
        edge = b - a
        length = torch.linalg.vector_norm(edge, dim=1)
        rel = poly - a[:, None, :]
        # Signed distance * edge length; >= 0 left of the edge (inside a CCW polygon).
        d = edge[:, None, 0] * rel[..., 1] - edge[:, None, 1] * rel[..., 0]
        d = d + (slack * length)[:, None]
        valid = slots[None, :] < count[:, None]
        nxt = torch.where(slots[None, :] + 1 < count[:, None], slots[None, :] + 1, 0)  # (P, 8)
        poly_n = torch.gather(poly, 1, nxt[..., None].expand(-1, -1, 2))
        d_n = torch.gather(d, 1, nxt)
        inside, inside_n = d >= 0, d_n >= 0
        keep_cur = valid & inside
        keep_cut = valid & (inside != inside_n)
        denom = torch.where(keep_cut, d - d_n, torch.ones_like(d))
        t = torch.where(keep_cut, d / denom, torch.zeros_like(d))
        cut = poly + t[..., None] * (poly_n - poly)
        cand = torch.stack([poly, cut], dim=2).reshape(n, 2 * _SLOTS, 2)
        ok = torch.stack([keep_cur, keep_cut], dim=2).reshape(n, 2 * _SLOTS)
        count = ok.sum(dim=1).clamp(max=_SLOTS)
        # Compact: the emitted vertices first, in order (a stable sort of "not emitted").
        order = torch.argsort((~ok).to(torch.int8), dim=1, stable=True)[:, :_SLOTS]
        poly = torch.gather(cand, 1, order[..., None].expand(-1, -1, 2))
    valid = slots[None, :] < count[:, None]
    poly = torch.where(valid[..., None], poly, poly[:, :1, :])  # unused slots repeat vertex 0
    x, y = poly[..., 0], poly[..., 1]
    xn, yn = torch.roll(x, -1, dims=1), torch.roll(y, -1, dims=1)
    area = 0.5 * (x * yn - xn * y).sum(dim=1)
    area = torch.where(count >= 3, area, torch.zeros_like(area))
    return area.clamp(min=0.0).to(dtype)


def bev_overlap(a: Tensor, b: Tensor) -> Tensor:
    """Exact BEV intersection areas (m^2) of broadcastable (..., 7+) boxes -> (...)."""
    a, b = _check(a, "a"), _check(b, "b")
    shape = torch.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    a7 = a[..., :7].expand(*shape, 7).reshape(-1, 7)
    b7 = b[..., :7].expand(*shape, 7).reshape(-1, 7)
    if a7.shape[0] == 0:
        return a7.new_zeros(shape)
    # Centre both boxes on the first one: areas are translation invariant, rounding is not.
    centre = a7[:, None, :2]
    pa = _offsets_bev(a7)
    pb = _offsets_bev(b7) + (b7[:, None, :2] - centre)
    return _clip_area(pa, pb).reshape(shape)


def _height_overlap(a: Tensor, b: Tensor) -> Tensor:
    lo = torch.maximum(a[..., 2] - 0.5 * a[..., 5], b[..., 2] - 0.5 * b[..., 5])
    hi = torch.minimum(a[..., 2] + 0.5 * a[..., 5], b[..., 2] + 0.5 * b[..., 5])
    return (hi - lo).clamp(min=0.0)


def _ratio(inter: Tensor, union: Tensor) -> Tensor:
    tiny = torch.finfo(union.dtype).tiny
    return inter / union.clamp(min=tiny)


def iou_bev_aligned(a: Tensor, b: Tensor) -> Tensor:
    """Rotated BEV IoU of broadcastable (..., 7+) boxes, element by element -> (...)."""
    inter = bev_overlap(a, b)
    union = a[..., 3] * a[..., 4] + b[..., 3] * b[..., 4] - inter
    return _ratio(inter, union)


def iou_3d_aligned(a: Tensor, b: Tensor) -> Tensor:
    """Rotated 3D IoU (BEV overlap x height overlap over the union volume) -> (...)."""
    inter = bev_overlap(a, b) * _height_overlap(a, b)
    union = a[..., 3] * a[..., 4] * a[..., 5] + b[..., 3] * b[..., 4] * b[..., 5] - inter
    return _ratio(inter, union)


def _pairwise(fn, a: Tensor, b: Tensor, candidates: Tensor | None) -> Tensor:
    """fn over all pairs of (..., N, 7+) and (..., M, 7+) -> (..., N, M), evaluated only where
    the boxes' circumscribed circles meet (and ``candidates`` is true); zero elsewhere."""
    a, b = _check(a, "a"), _check(b, "b")
    pa, pb = a[..., :, None, :7], b[..., None, :, :7]
    shape = torch.broadcast_shapes(pa.shape[:-1], pb.shape[:-1])
    radius_a = 0.5 * torch.hypot(a[..., 3], a[..., 4])[..., :, None]
    radius_b = 0.5 * torch.hypot(b[..., 3], b[..., 4])[..., None, :]
    dist = torch.hypot(pa[..., 0] - pb[..., 0], pa[..., 1] - pb[..., 1])
    near = (dist <= (radius_a + radius_b) * (1.0 + 1e-6)).expand(shape)
    if candidates is not None:
        near = near & candidates.expand(shape)
    out = torch.zeros(shape, dtype=torch.promote_types(a.dtype, b.dtype), device=a.device)
    if bool(near.any()):
        out[near] = fn(pa.expand(*shape, 7)[near], pb.expand(*shape, 7)[near]).to(out.dtype)
    return out


def iou_bev(a: Tensor, b: Tensor, candidates: Tensor | None = None) -> Tensor:
    """Pairwise rotated BEV IoU: (..., N, 7+) x (..., M, 7+) -> (..., N, M).

    ``candidates`` (broadcastable to (..., N, M), bool): pairs to evaluate (others give 0), e.g.
    a same-class mask; pairs whose circumscribed circles do not meet are 0 without clipping.
    """
    return _pairwise(iou_bev_aligned, a, b, candidates)


def iou_3d(a: Tensor, b: Tensor, candidates: Tensor | None = None) -> Tensor:
    """Pairwise rotated 3D IoU: (..., N, 7+) x (..., M, 7+) -> (..., N, M) (see :func:`iou_bev`)."""
    return _pairwise(iou_3d_aligned, a, b, candidates)


def points_in_boxes(points: Tensor, boxes: Tensor) -> Tensor:
    """(N, 3+) points x, y, z (m) and (M, 7+) boxes -> (N, M) bool: the point lies inside the
    box or on its surface (local |x| <= l/2, |y| <= w/2, |z - z_c| <= h/2)."""
    boxes = _check(boxes, "boxes")
    if points.shape[-1] < 3:
        raise ValueError(f"points must have >= 3 columns (x, y, z), got {tuple(points.shape)}")
    dx = points[:, None, 0] - boxes[None, :, 0]
    dy = points[:, None, 1] - boxes[None, :, 1]
    c, s = torch.cos(boxes[None, :, 6]), torch.sin(boxes[None, :, 6])
    along = c * dx + s * dy
    across = -s * dx + c * dy
    return (
        (along.abs() <= 0.5 * boxes[None, :, 4])
        & (across.abs() <= 0.5 * boxes[None, :, 3])
        & ((points[:, None, 2] - boxes[None, :, 2]).abs() <= 0.5 * boxes[None, :, 5])
    )
