"""Vectorised numpy twin of the rotated-overlap part of :mod:`easypoly.geometry._kernels`.

Same inputs and outputs (to rounding) without numba: every pair is processed at once with
fixed-size arrays. Intersection: the vertices of the intersection of two convex polygons are
the corners of each inside the other plus the edge-edge crossings; sorted by angle around
their mean, the shoelace formula gives the area. Hull: Andrew's monotone chain over the 8
corners, step by step as the kernel runs it, every pair at once (an earlier test of every
corner pair as a candidate edge needed tolerances that near-coincident and near-collinear
corners of boxes turned by 1e-10 to 1e-6 rad defeated).
"""

from __future__ import annotations

import numpy as np

_TOL = 1e-9  # m^2 (cross products) / m (distances); far below any box size in use
_CHUNK = 2048  # pairs per vectorised batch


def _cross(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return ax * by - ay * bx


def _intersection_area(pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """(K,) intersection areas of the convex CCW quadrilaterals pa, pb (K, 4, 2)."""
    ea = np.roll(pa, -1, axis=1) - pa
    eb = np.roll(pb, -1, axis=1) - pb

    def inside(p: np.ndarray, q: np.ndarray, eq: np.ndarray) -> np.ndarray:
        # (K, 4): corner p[:, c] is left of (or on) every edge of q.
        rel = p[:, None, :, :] - q[:, :, None, :]  # (K, edge, corner, 2)
        s = _cross(eq[:, :, None, 0], eq[:, :, None, 1], rel[..., 0], rel[..., 1])
        return np.all(s >= -_TOL, axis=1)

    in_a = inside(pa, pb, eb)
    in_b = inside(pb, pa, ea)

    # Edge i of a (p + t r) against edge j of b (q + u s), shapes (K, 4, 4).
    rx, ry = ea[:, :, None, 0], ea[:, :, None, 1]
    sx, sy = eb[:, None, :, 0], eb[:, None, :, 1]
    qpx = pb[:, None, :, 0] - pa[:, :, None, 0]
    qpy = pb[:, None, :, 1] - pa[:, :, None, 1]
    denom = _cross(rx, ry, sx, sy)
    ok = np.abs(denom) > 1e-12
    safe = np.where(ok, denom, 1.0)
    t = _cross(qpx, qpy, sx, sy) / safe
    u = _cross(qpx, qpy, rx, ry) / safe
    ok &= (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
    cx = pa[:, :, None, 0] + t * rx
    cy = pa[:, :, None, 1] + t * ry

    k = pa.shape[0]
    px = np.concatenate([pa[..., 0], pb[..., 0], cx.reshape(k, 16)], axis=1)  # (K, 24)
    py = np.concatenate([pa[..., 1], pb[..., 1], cy.reshape(k, 16)], axis=1)
    valid = np.concatenate([in_a, in_b, ok.reshape(k, 16)], axis=1)
    count = valid.sum(axis=1)
    denom_n = np.maximum(count, 1)
    mx = np.where(valid, px, 0.0).sum(axis=1) / denom_n
    my = np.where(valid, py, 0.0).sum(axis=1) / denom_n
    angle = np.where(valid, np.arctan2(py - my[:, None], px - mx[:, None]), np.inf)
    order = np.argsort(angle, axis=1, kind="stable")
    sx_ = np.take_along_axis(px, order, axis=1)
    sy_ = np.take_along_axis(py, order, axis=1)
    svalid = np.take_along_axis(valid, order, axis=1)
    # Pad the invalid tail with the first vertex: repeated points add no area.
    sx_ = np.where(svalid, sx_, sx_[:, :1])
    sy_ = np.where(svalid, sy_, sy_[:, :1])
    sx_ -= mx[:, None]
    sy_ -= my[:, None]
    area = 0.5 * np.sum(sx_ * np.roll(sy_, -1, axis=1) - np.roll(sx_, -1, axis=1) * sy_, axis=1)
    return np.where(count >= 3, np.maximum(area, 0.0), 0.0)


def _hull_area(pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """(K,) areas of the convex hulls of the 8 corners of pa, pb (K, 4, 2): Andrew's monotone
    chain, as the numba kernel runs it (same sort, same turn test), vectorised over the pairs:
    the chain of every pair advances one point per step and pops while its last turn is not
    to the left."""
    p = np.concatenate([pa, pb], axis=1)  # (K, 8, 2)
    order = np.lexsort((p[..., 1], p[..., 0]), axis=-1)
    pts = np.take_along_axis(p, order[..., None], axis=1)
    k = p.shape[0]
    rows = np.arange(k)
    chain = np.zeros((k, 16, 2))
    h = np.zeros(k, dtype=np.int64)
    lower = np.zeros(k, dtype=np.int64)
    for step in range(15):  # lower hull over points 0..7, then upper over 6..0
        m = step if step < 8 else 14 - step
        floor = np.full(k, 2) if step < 8 else lower + 1
        x, y = pts[:, m, 0], pts[:, m, 1]
        while True:
            live = h >= floor
            a = chain[rows, np.maximum(h - 2, 0)]
            b = chain[rows, np.maximum(h - 1, 0)]
            turn = (b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (b[:, 1] - a[:, 1]) * (x - a[:, 0])
            pop = live & ~(turn > 0.0)
            if not pop.any():
                break
            h -= pop
        chain[rows, h, 0] = x
        chain[rows, h, 1] = y
        h += 1
        if step == 7:
            lower = h.copy()
    nxt = np.roll(chain, -1, axis=1)
    terms = chain[..., 0] * nxt[..., 1] - nxt[..., 0] * chain[..., 1]
    inside = np.arange(16)[None, :] < (h - 1)[:, None]  # the chain's last point repeats its first
    return 0.5 * np.sum(np.where(inside, terms, 0.0), axis=1)


def bev_overlap_numpy(
    off_a: np.ndarray,
    ctr_a: np.ndarray,
    off_b: np.ndarray,
    ctr_b: np.ndarray,
    ia: np.ndarray,
    ib: np.ndarray,
    intersect: np.ndarray,
    want_hull: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """(inter, hull) areas (K,) for the pairs; hull is zeros unless ``want_hull``."""
    k = ia.shape[0]
    inter = np.zeros(k)
    hull = np.zeros(k)
    if k == 0:
        return inter, hull
    for lo in range(0, k, _CHUNK):  # bounded temporaries: the hull test is (chunk, 8, 8, 8)
        i, j = ia[lo : lo + _CHUNK], ib[lo : lo + _CHUNK]
        d = ctr_b[j] - ctr_a[i]  # (chunk, 2): coordinates relative to a's centre
        pa = off_a[i]
        pb = off_b[j] + d[:, None, :]
        sel = np.flatnonzero(intersect[lo : lo + _CHUNK])
        if sel.size:
            inter[lo + sel] = _intersection_area(pa[sel], pb[sel])
        if want_hull:
            hull[lo : lo + _CHUNK] = _hull_area(pa, pb)
    return inter, hull
