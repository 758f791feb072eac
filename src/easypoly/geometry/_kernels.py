"""Scalar geometry kernels (numba when enabled, else plain Python; see ``easypoly._numba``).

They mirror the vectorised numpy functions of :mod:`easypoly.geometry.overlap` formula by
formula; the tests check that both give the same values. Boxes come packed as (N, 9) rows
``x, y, z, w, l, h, yaw, cos(yaw), sin(yaw)`` (:func:`pack`). Polygon coordinates are taken
relative to the first box's centre, for precision.

Performance note: the per-pair loop lives in :func:`values_into` and touches arrays only
there; helpers take and return scalars. (Passing arrays to a helper per pair costs numba a
reference-count round trip per array and call, which dominated the run time.)
"""

from __future__ import annotations

import math

import numpy as np

from easypoly._numba import njit

# Metric codes (registry.Metric.code), plus two raw-area outputs used by bev_overlap.
IOU_BEV, IOU_3D, GIOU_BEV, GIOU_3D, A_IOU_BEV, A_GIOU_BEV, A_GIOU_3D, D_EUCL, D_CENTER = range(9)
INTER_AREA, HULL_AREA = 9, 10
D_CENTER_3D = 11

_TINY = 1e-12
# Rows of the (WORK_ROWS, 2) scratch array: corners of a and b, clip buffers, hull buffers.
_PA, _PB, _POLY, _TMP, _PTS, _CHAIN = 0, 4, 8, 24, 40, 48
WORK_ROWS = 65


def pack(box7: np.ndarray) -> np.ndarray:
    """(N, 9) contiguous rows ``x, y, z, w, l, h, yaw, cos(yaw), sin(yaw)``."""
    out = np.empty((box7.shape[0], 9))
    out[:, :7] = box7
    out[:, 7] = np.cos(box7[:, 6])
    out[:, 8] = np.sin(box7[:, 6])
    return out


@njit(boundscheck=False)
def _corners_into(work, row, ox, oy, w, l, c, s) -> None:
    """Write the 4 BEV corners (CCW from front-left) of a box centred at (ox, oy) to work[row:]."""
    hl = 0.5 * l
    hw = 0.5 * w
    work[row, 0] = ox + (c * hl - s * hw)
    work[row, 1] = oy + (s * hl + c * hw)
    work[row + 1, 0] = ox + (-c * hl - s * hw)
    work[row + 1, 1] = oy + (-s * hl + c * hw)
    work[row + 2, 0] = ox + (-c * hl + s * hw)
    work[row + 2, 1] = oy + (-s * hl - c * hw)
    work[row + 3, 0] = ox + (c * hl + s * hw)
    work[row + 3, 1] = oy + (s * hl - c * hw)


@njit(boundscheck=False)
def _heights(za, ha, zb, hb):
    """(overlap, span) of the height intervals [z - h/2, z + h/2] of two boxes (m)."""
    top_a = za + 0.5 * ha
    top_b = zb + 0.5 * hb
    bot_a = za - 0.5 * ha
    bot_b = zb - 0.5 * hb
    return max(min(top_a, top_b) - max(bot_a, bot_b), 0.0), max(top_a, top_b) - min(bot_a, bot_b)


@njit(boundscheck=False)
def _envelope_areas(xa, ya, wa, la, ca, sa, xb, yb, wb, lb, cb, sb):
    """(intersection, area_a, area_b, enclosing) of the axis-aligned BEV envelopes (m^2)."""
    hxa = 0.5 * (la * abs(ca) + wa * abs(sa))
    hya = 0.5 * (la * abs(sa) + wa * abs(ca))
    hxb = 0.5 * (lb * abs(cb) + wb * abs(sb))
    hyb = 0.5 * (lb * abs(sb) + wb * abs(cb))
    ax0, ax1, ay0, ay1 = xa - hxa, xa + hxa, ya - hya, ya + hya
    bx0, bx1, by0, by1 = xb - hxb, xb + hxb, yb - hyb, yb + hyb
    inter = max(min(ax1, bx1) - max(ax0, bx0), 0.0) * max(min(ay1, by1) - max(ay0, by0), 0.0)
    area_a = (ax1 - ax0) * (ay1 - ay0)
    area_b = (bx1 - bx0) * (by1 - by0)
    enclosing = (max(ax1, bx1) - min(ax0, bx0)) * (max(ay1, by1) - min(ay0, by0))
    return inter, area_a, area_b, enclosing


@njit(boundscheck=False)
def _ratio_value(inter, union, enclosing, generalised):
    """IoU (clipped to [0, 1]) or GIoU (clipped to [-1, 1]) from the areas or volumes."""
    value = inter / max(union, _TINY)
    if generalised:
        value -= (enclosing - union) / max(enclosing, _TINY)
        return min(max(value, -1.0), 1.0)  # clip rounding beyond the exact bounds
    return min(max(value, 0.0), 1.0)


@njit(boundscheck=False)
def values_into(code, a, b, ia, ib, n, out, work) -> None:
    """out[k] = value of metric ``code`` for the pair (a[ia[k]], b[ib[k]]), k < n.

    ``a``, ``b``: packed boxes (see :func:`pack`); ``work``: (WORK_ROWS, 2) scratch. The
    rotated intersection is clipped (Sutherland-Hodgman) only when the circumscribed circles
    meet; the hull is Andrew's monotone chain over the 8 corners.
    """
    three_d = code == IOU_3D or code == GIOU_3D or code == A_GIOU_3D
    generalised = code == GIOU_BEV or code == GIOU_3D or code == A_GIOU_BEV or code == A_GIOU_3D
    envelope = code == A_IOU_BEV or code == A_GIOU_BEV or code == A_GIOU_3D
    want_inter = code == IOU_BEV or code == IOU_3D or code == GIOU_BEV or code == GIOU_3D
    want_inter = want_inter or code == INTER_AREA
    want_hull = code == GIOU_BEV or code == GIOU_3D or code == HULL_AREA
    for k in range(n):
        i = ia[k]
        j = ib[k]
        dx = b[j, 0] - a[i, 0]
        dy = b[j, 1] - a[i, 1]
        if code == D_CENTER:
            out[k] = math.hypot(dx, dy)
            continue
        if code == D_CENTER_3D:
            dz = b[j, 2] - a[i, 2]
            out[k] = math.sqrt(dx * dx + dy * dy + dz * dz)
            continue
        if code == D_EUCL:
            acc = 0.0
            for f in range(6):
                d = a[i, f] - b[j, f]
                acc += d * d
            out[k] = math.sqrt(acc) * (2.0 - math.cos(a[i, 6] - b[j, 6]))
            continue

        if envelope:
            inter, area_a, area_b, enclosing = _envelope_areas(
                a[i, 0], a[i, 1], a[i, 3], a[i, 4], a[i, 7], a[i, 8],
                b[j, 0], b[j, 1], b[j, 3], b[j, 4], b[j, 7], b[j, 8],
            )  # fmt: skip
        else:
            # Corners, counter-clockwise from front-left, relative to a's centre.
            _corners_into(work, _PA, 0.0, 0.0, a[i, 3], a[i, 4], a[i, 7], a[i, 8])
            _corners_into(work, _PB, dx, dy, b[j, 3], b[j, 4], b[j, 7], b[j, 8])

            inter = 0.0
            radius = 0.5 * (math.hypot(a[i, 3], a[i, 4]) + math.hypot(b[j, 3], b[j, 4]))
            if want_inter and dx * dx + dy * dy <= radius * radius * (1.0 + 1e-9):
                # Clip a's quadrilateral by each edge of b's (Sutherland-Hodgman).
                m_count = 4
                for m in range(4):
                    work[_POLY + m, 0] = work[_PA + m, 0]
                    work[_POLY + m, 1] = work[_PA + m, 1]
                for e in range(4):
                    if m_count == 0:
                        break
                    e1 = e + 1 if e < 3 else 0
                    c0x = work[_PB + e, 0]
                    c0y = work[_PB + e, 1]
                    ex = work[_PB + e1, 0] - c0x
                    ey = work[_PB + e1, 1] - c0y
                    nn = 0
                    for m in range(m_count):
                        q = m + 1 if m < m_count - 1 else 0
                        px = work[_POLY + m, 0]
                        py = work[_POLY + m, 1]
                        qx = work[_POLY + q, 0]
                        qy = work[_POLY + q, 1]
                        sp = ex * (py - c0y) - ey * (px - c0x)
                        sq = ex * (qy - c0y) - ey * (qx - c0x)
                        if sp >= 0.0:
                            work[_TMP + nn, 0] = px
                            work[_TMP + nn, 1] = py
                            nn += 1
                            if sq < 0.0:
                                t = sp / (sp - sq)
                                work[_TMP + nn, 0] = px + t * (qx - px)
                                work[_TMP + nn, 1] = py + t * (qy - py)
                                nn += 1
                        elif sq >= 0.0:
                            t = sp / (sp - sq)
                            work[_TMP + nn, 0] = px + t * (qx - px)
                            work[_TMP + nn, 1] = py + t * (qy - py)
                            nn += 1
                    for m in range(nn):
                        work[_POLY + m, 0] = work[_TMP + m, 0]
                        work[_POLY + m, 1] = work[_TMP + m, 1]
                    m_count = nn
                area = 0.0
                for m in range(m_count):
                    q = m + 1 if m < m_count - 1 else 0
                    area += work[_POLY + m, 0] * work[_POLY + q, 1]
                    area -= work[_POLY + q, 0] * work[_POLY + m, 1]
                inter = max(0.5 * area, 0.0)

            enclosing = 0.0
            if want_hull:
                for m in range(8):  # the 8 corners, insertion-sorted by (x, y)
                    x = work[m, 0]
                    y = work[m, 1]
                    p = m - 1
                    while p >= 0 and (
                        work[_PTS + p, 0] > x or (work[_PTS + p, 0] == x and work[_PTS + p, 1] > y)
                    ):
                        work[_PTS + p + 1, 0] = work[_PTS + p, 0]
                        work[_PTS + p + 1, 1] = work[_PTS + p, 1]
                        p -= 1
                    work[_PTS + p + 1, 0] = x
                    work[_PTS + p + 1, 1] = y
                h = 0
                lower = 0
                for step in range(15):  # lower hull over points 0..7, then upper over 6..0
                    m = step if step < 8 else 14 - step
                    floor = 2 if step < 8 else lower + 1
                    x = work[_PTS + m, 0]
                    y = work[_PTS + m, 1]
                    while h >= floor:
                        ax = work[_CHAIN + h - 2, 0]
                        ay = work[_CHAIN + h - 2, 1]
                        bx = work[_CHAIN + h - 1, 0]
                        by = work[_CHAIN + h - 1, 1]
                        if (bx - ax) * (y - ay) - (by - ay) * (x - ax) > 0.0:
                            break
                        h -= 1
                    work[_CHAIN + h, 0] = x
                    work[_CHAIN + h, 1] = y
                    h += 1
                    if step == 7:
                        lower = h
                area = 0.0  # the chain's last point repeats its first
                for m in range(h - 1):
                    area += work[_CHAIN + m, 0] * work[_CHAIN + m + 1, 1]
                    area -= work[_CHAIN + m + 1, 0] * work[_CHAIN + m, 1]
                enclosing = 0.5 * area
            if code == INTER_AREA:
                out[k] = inter
                continue
            if code == HULL_AREA:
                out[k] = enclosing
                continue
            area_a = a[i, 3] * a[i, 4]
            area_b = b[j, 3] * b[j, 4]

        if three_d:
            overlap_h, span_h = _heights(a[i, 2], a[i, 5], b[j, 2], b[j, 5])
            inter = inter * overlap_h
            area_a = area_a * a[i, 5]
            area_b = area_b * b[j, 5]
            enclosing = enclosing * span_h
        out[k] = _ratio_value(inter, area_a + area_b - inter, enclosing, generalised)


@njit(boundscheck=False)
def nms_kernel(center, size, yaw, cos, sin, label, score, code_of, thr_of, dist_of, scale_of,
               max_dist2, alive) -> None:  # fmt: skip
    """Greedy class-wise (Scale-)NMS of N boxes: clear ``alive[v]`` for every box suppressed.

    ``center``, ``size`` (N, 3), ``yaw``, ``cos``, ``sin`` (its cosine and sine), ``label``
    (int class ids), ``score`` (N,) each: the boxes. ``code_of``/``thr_of``/``dist_of``/
    ``scale_of``: per class id the metric code (-1: no NMS), threshold, whether the metric is
    a distance (conflict when value < thr; else when value > thr) and the size factor. The
    boxes of classes with NMS are visited by class, by descending score within a class (ties:
    lower index first; the order of ``np.lexsort((-score, label))``); a box still alive
    suppresses the later ones of its class that conflict with it. Pairs farther apart than
    sqrt(max_dist2) are never compared.
    """
    n = label.shape[0]
    active = np.empty(n, dtype=np.int64)  # boxes of classes with NMS, ascending
    m = 0
    for i in range(n):
        if code_of[label[i]] >= 0:
            active[m] = i
            m += 1
    if m < 2:
        return
    active = active[:m]
    neg = np.empty(m)
    for p in range(m):
        neg[p] = -score[active[p]]
    by_score = np.argsort(neg, kind="mergesort")  # stable
    start = np.zeros(code_of.shape[0] + 1, dtype=np.int64)  # counting sort by class (stable)
    for p in range(m):
        start[label[active[p]] + 1] += 1
    for c in range(code_of.shape[0]):
        start[c + 1] += start[c]
    order = np.empty(m, dtype=np.int64)
    for p in range(m):
        u = active[by_score[p]]
        order[start[label[u]]] = u
        start[label[u]] += 1
    a = np.empty((n, 9))  # packed (see pack), sizes scaled
    for p in range(m):
        u = active[p]
        f = scale_of[label[u]]
        for d in range(3):
            a[u, d] = center[u, d]
            a[u, 3 + d] = size[u, d] * f
        a[u, 6] = yaw[u]
        a[u, 7] = cos[u]
        a[u, 8] = sin[u]
    work = np.empty((WORK_ROWS, 2))
    ia = np.empty(m, dtype=np.int64)
    ib = np.empty(m, dtype=np.int64)
    values = np.empty(m)
    for r in range(m):
        u = order[r]
        if not alive[u]:
            continue
        cls = label[u]
        count = 0
        for t in range(r + 1, m):
            v = order[t]
            if label[v] != cls:
                break
            if not alive[v]:
                continue
            dx = a[v, 0] - a[u, 0]
            dy = a[v, 1] - a[u, 1]
            if dx * dx + dy * dy <= max_dist2:
                ia[count] = u
                ib[count] = v
                count += 1
        if count == 0:
            continue
        values_into(code_of[cls], a, a, ia, ib, count, values, work)
        thr = thr_of[cls]
        for q in range(count):
            if (values[q] < thr) if dist_of[cls] else (values[q] > thr):
                alive[ib[q]] = False


@njit(boundscheck=False)
def gate_kernel(a, b, label_a, label_b, with_labels, max_dist):
    """(ia, ib) int64 pairs of the sweep with BEV centre distance <= max_dist.

    ``a`` (M, 7), ``b`` (N, 7) boxes (M, N > 0); ``label_a`` (M,), ``label_b`` (N,) float
    class ids, read when ``with_labels``. The sweep keys are x, with labels shifted by class
    as in ``gating._sweep_keys``; b's keys are sorted stably, and box i of a meets the b boxes whose
    keys lie in [key_a[i] - max_dist, key_a[i] + max_dist] (found by binary search, as
    ``np.searchsorted`` left/right), in the same order as the numpy path of
    ``gating.candidate_pairs``.
    """
    m = a.shape[0]
    n = b.shape[0]
    key_a = np.empty(m)
    key_b = np.empty(n)
    for i in range(m):
        key_a[i] = a[i, 0]
    for j in range(n):
        key_b[j] = b[j, 0]
    if with_labels:
        x_min = min(key_a.min(), key_b.min())
        stride = max(key_a.max(), key_b.max()) - x_min + 2.0 * max_dist + 1.0
        for i in range(m):
            key_a[i] = (key_a[i] - x_min) + label_a[i] * stride
        for j in range(n):
            key_b[j] = (key_b[j] - x_min) + label_b[j] * stride
    order = np.argsort(key_b, kind="mergesort")  # stable
    kb = key_b[order]
    lo = np.empty(m, dtype=np.int64)
    hi = np.empty(m, dtype=np.int64)
    total = 0
    for i in range(m):
        low = key_a[i] - max_dist
        left, right = 0, n
        while left < right:  # first t with kb[t] >= low
            mid = (left + right) // 2
            if kb[mid] < low:
                left = mid + 1
            else:
                right = mid
        lo[i] = left
        high = key_a[i] + max_dist
        right = n
        while left < right:  # first t with kb[t] > high
            mid = (left + right) // 2
            if kb[mid] <= high:
                left = mid + 1
            else:
                right = mid
        hi[i] = left
        total += hi[i] - lo[i]
    ia = np.empty(total, dtype=np.int64)
    ib = np.empty(total, dtype=np.int64)
    max_dist2 = max_dist * max_dist
    count = 0
    for i in range(m):
        for t in range(lo[i], hi[i]):
            j = order[t]
            dx = a[i, 0] - b[j, 0]
            dy = a[i, 1] - b[j, 1]
            if dx * dx + dy * dy <= max_dist2:
                ia[count] = i
                ib[count] = j
                count += 1
    return ia[:count], ib[:count]
