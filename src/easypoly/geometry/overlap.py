"""Pair metrics: overlaps (IoU/GIoU, exact for rotated boxes, or on axis-aligned envelopes)
and distances, each evaluated on K pairs ``(a7[ia], b7[ib])``.

Every ``pairs_*`` function here is the vectorised numpy version, ``f(a7, b7, ia, ib) -> (K,)``,
returning the metric's natural value (overlap ratio, or distance in m); ``pairs_kernel`` runs
their scalar numba twin (``_kernels.values_into``). :mod:`easypoly.geometry.registry` picks
one and turns the values into similarity matrices. Definitions (I: intersection, U: union,
C: smallest enclosing shape):

* ``iou = I / U``; ``giou = I / U - (C - U) / C`` with C the convex hull of the 8 BEV corners
  (BEV) or that hull times the union height span (3D); values in [0, 1] and [-1, 1].
* ``a_*``: the same on the global axis-aligned envelopes of the BEV boxes (C: their enclosing
  axis-aligned rectangle), as in Fast-Poly; 3D multiplies in the height overlap / span.
* ``d_eucl`` (Poly-MOT): ``||(x, y, z, w, l, h)_a - (x, y, z, w, l, h)_b|| * (2 - cos dyaw)``;
  the yaw factor in [1, 3] punishes heading differences (so it is *not* invariant to yaw + pi).
* ``d_center``: BEV centre distance; ``d_center_3d``: 3D centre distance (AB3DMOT's dist_3d).
"""

from __future__ import annotations

import numpy as np

from easypoly import _numba
from easypoly.boxes import Box7
from easypoly.geometry import _kernels
from easypoly.geometry._overlap_numpy import bev_overlap_numpy
from easypoly.geometry.corners import corner_offsets_bev, envelope_bev

__all__ = [
    "bev_overlap",
    "pairs_kernel",
    "pairs_iou_bev",
    "pairs_iou_3d",
    "pairs_giou_bev",
    "pairs_giou_3d",
    "pairs_a_iou_bev",
    "pairs_a_giou_bev",
    "pairs_a_giou_3d",
    "pairs_d_eucl",
    "pairs_d_center",
    "pairs_d_center_3d",
]

_TINY = 1e-12


def bev_overlap(
    a7: np.ndarray,
    b7: np.ndarray,
    ia: np.ndarray,
    ib: np.ndarray,
    want_hull: bool,
    backend: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """BEV intersection and convex-hull areas (m^2), each (K,), of the rotated pairs.

    Pairs whose circumscribed circles are apart get intersection 0 without clipping. ``hull`` is
    zeros unless ``want_hull``. ``backend``: "numba" (the scalar kernel; plain Python when numba
    is off), "numpy" (vectorised), or None: numba if enabled, else numpy.
    """
    ia = np.ascontiguousarray(ia, dtype=np.int64)
    ib = np.ascontiguousarray(ib, dtype=np.int64)
    if backend is None:
        backend = "numba" if _numba.enabled() else "numpy"
    if backend == "numba":
        inter = pairs_kernel(_kernels.INTER_AREA, a7, b7, ia, ib)
        hull = pairs_kernel(_kernels.HULL_AREA, a7, b7, ia, ib) if want_hull else np.zeros(ia.size)
        return inter, hull
    if backend != "numpy":
        raise ValueError(f"backend must be 'numba', 'numpy' or None, got {backend!r}")
    same = b7 is a7
    off_a = corner_offsets_bev(a7)
    off_b = off_a if same else corner_offsets_bev(b7)
    ra = 0.5 * np.hypot(a7[:, Box7.W], a7[:, Box7.L])
    rb = ra if same else 0.5 * np.hypot(b7[:, Box7.W], b7[:, Box7.L])
    d2 = np.sum((a7[ia, Box7.XY] - b7[ib, Box7.XY]) ** 2, axis=1)
    intersect = d2 <= (ra[ia] + rb[ib]) ** 2 * (1.0 + 1e-9)
    return bev_overlap_numpy(
        off_a, a7[:, Box7.XY], off_b, b7[:, Box7.XY], ia, ib, intersect, want_hull
    )


def pairs_kernel(code: int, a7: np.ndarray, b7: np.ndarray, ia, ib) -> np.ndarray:
    """(K,) values of kernel metric ``code`` (see ``_kernels``) for the pairs, via the kernel."""
    ia = np.ascontiguousarray(ia, dtype=np.int64)
    ib = np.ascontiguousarray(ib, dtype=np.int64)
    out = np.empty(ia.shape[0])
    if ia.shape[0]:
        a = _kernels.pack(a7)
        b = a if b7 is a7 else _kernels.pack(b7)
        work = np.empty((_kernels.WORK_ROWS, 2))
        _kernels.values_into(code, a, b, ia, ib, ia.shape[0], out, work)
    return out


def _heights(a7, b7, ia, ib) -> tuple[np.ndarray, np.ndarray]:
    """(overlap, span) of the height intervals of the pairs (m)."""
    top_a = a7[ia, Box7.Z] + 0.5 * a7[ia, Box7.H]
    top_b = b7[ib, Box7.Z] + 0.5 * b7[ib, Box7.H]
    bot_a = a7[ia, Box7.Z] - 0.5 * a7[ia, Box7.H]
    bot_b = b7[ib, Box7.Z] - 0.5 * b7[ib, Box7.H]
    overlap = np.maximum(np.minimum(top_a, top_b) - np.maximum(bot_a, bot_b), 0.0)
    span = np.maximum(top_a, top_b) - np.minimum(bot_a, bot_b)
    return overlap, span


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    return num / np.maximum(den, _TINY)


def _iou(inter: np.ndarray, union: np.ndarray) -> np.ndarray:
    return np.clip(_ratio(inter, union), 0.0, 1.0)  # clip rounding beyond the exact bounds


def _giou(inter: np.ndarray, union: np.ndarray, enclosing: np.ndarray) -> np.ndarray:
    return np.clip(_ratio(inter, union) - _ratio(enclosing - union, enclosing), -1.0, 1.0)


def _rotated_areas(a7, b7, ia, ib, want_hull: bool):
    """(intersection, union, hull) BEV areas of the rotated pairs (m^2; hull 0 unless
    ``want_hull``)."""
    inter, hull = bev_overlap(a7, b7, ia, ib, want_hull=want_hull, backend="numpy")
    union = a7[ia, Box7.W] * a7[ia, Box7.L] + b7[ib, Box7.W] * b7[ib, Box7.L] - inter
    return inter, union, hull


def _rotated_volumes(a7, b7, ia, ib, want_hull: bool):
    """(intersection, union, enclosing) volumes of the rotated pairs (m^3): BEV intersection
    times height overlap; hull area times height span (0 unless ``want_hull``)."""
    inter, hull = bev_overlap(a7, b7, ia, ib, want_hull=want_hull, backend="numpy")
    overlap, span = _heights(a7, b7, ia, ib)
    inter3 = inter * overlap
    union3 = np.prod(a7[ia, Box7.SIZE], axis=1) + np.prod(b7[ib, Box7.SIZE], axis=1) - inter3
    return inter3, union3, hull * span


def pairs_iou_bev(a7, b7, ia, ib) -> np.ndarray:
    """Rotated BEV IoU of the pairs, in [0, 1]."""
    inter, union, _ = _rotated_areas(a7, b7, ia, ib, want_hull=False)
    return _iou(inter, union)


def pairs_giou_bev(a7, b7, ia, ib) -> np.ndarray:
    """Rotated BEV GIoU of the pairs (convex-hull enclosing area), in [-1, 1]."""
    return _giou(*_rotated_areas(a7, b7, ia, ib, want_hull=True))


def pairs_iou_3d(a7, b7, ia, ib) -> np.ndarray:
    """Rotated 3D IoU of the pairs (BEV intersection times height overlap), in [0, 1]."""
    inter3, union3, _ = _rotated_volumes(a7, b7, ia, ib, want_hull=False)
    return _iou(inter3, union3)


def pairs_giou_3d(a7, b7, ia, ib) -> np.ndarray:
    """Rotated 3D GIoU of the pairs (hull area times height span encloses), in [-1, 1]."""
    return _giou(*_rotated_volumes(a7, b7, ia, ib, want_hull=True))


def _envelopes(a7, b7, ia, ib) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Envelope (intersection, area_a, area_b, enclosing) areas of the pairs (m^2)."""
    env_a = envelope_bev(a7)
    env_b = env_a if b7 is a7 else envelope_bev(b7)
    ea, eb = env_a[ia], env_b[ib]
    lo = np.maximum(ea[:, :2], eb[:, :2])
    hi = np.minimum(ea[:, 2:], eb[:, 2:])
    inter = np.prod(np.maximum(hi - lo, 0.0), axis=1)
    area_a = np.prod(ea[:, 2:] - ea[:, :2], axis=1)
    area_b = np.prod(eb[:, 2:] - eb[:, :2], axis=1)
    enclosing = np.prod(np.maximum(ea[:, 2:], eb[:, 2:]) - np.minimum(ea[:, :2], eb[:, :2]), 1)
    return inter, area_a, area_b, enclosing


def pairs_a_iou_bev(a7, b7, ia, ib) -> np.ndarray:
    """IoU of the axis-aligned BEV envelopes of the pairs, in [0, 1]."""
    inter, area_a, area_b, _ = _envelopes(a7, b7, ia, ib)
    return _iou(inter, area_a + area_b - inter)


def pairs_a_giou_bev(a7, b7, ia, ib) -> np.ndarray:
    """GIoU of the axis-aligned BEV envelopes of the pairs, in [-1, 1]."""
    inter, area_a, area_b, enclosing = _envelopes(a7, b7, ia, ib)
    return _giou(inter, area_a + area_b - inter, enclosing)


def pairs_a_giou_3d(a7, b7, ia, ib) -> np.ndarray:
    """3D GIoU of the axis-aligned envelopes (envelope x height) of the pairs, in [-1, 1]."""
    inter, area_a, area_b, enclosing = _envelopes(a7, b7, ia, ib)
    overlap, span = _heights(a7, b7, ia, ib)
    inter3 = inter * overlap
    union3 = area_a * a7[ia, Box7.H] + area_b * b7[ib, Box7.H] - inter3
    return _giou(inter3, union3, enclosing * span)


def pairs_d_eucl(a7, b7, ia, ib) -> np.ndarray:
    """Poly-MOT's Euclidean distance over centre and size with the yaw factor (m, >= 0)."""
    diff = a7[ia, Box7.NO_YAW] - b7[ib, Box7.NO_YAW]
    yaw_factor = 2.0 - np.cos(a7[ia, Box7.YAW] - b7[ib, Box7.YAW])
    return np.sqrt(np.sum(diff * diff, axis=1)) * yaw_factor


def pairs_d_center(a7, b7, ia, ib) -> np.ndarray:
    """BEV centre distance of the pairs (m)."""
    return np.hypot(a7[ia, Box7.X] - b7[ib, Box7.X], a7[ia, Box7.Y] - b7[ib, Box7.Y])


def pairs_d_center_3d(a7, b7, ia, ib) -> np.ndarray:
    """3D centre distance of the pairs (m)."""
    diff = a7[ia, Box7.CENTER] - b7[ib, Box7.CENTER]
    return np.sqrt(np.sum(diff * diff, axis=1))
