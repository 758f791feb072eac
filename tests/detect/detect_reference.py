"""Independent references for the easypoly.detect tests: plain-Python brute-force NMS loops
(Shapely IoU), a numpy implementation of the same NMS rules (tracker-side numpy IoU), and the
straightforward CIoU / QFL formulas. Nothing here imports easypoly.detect."""

from __future__ import annotations

import math

import numpy as np

from easypoly import geometry as tracker_geometry


# --- IoU -----------------------------------------------------------------------------------
def polygon(box):
    """Shapely polygon of a box7 row."""
    from shapely.geometry import Polygon

    x, y, _, w, l, _, yaw = (float(v) for v in box[:7])
    c, s = math.cos(yaw), math.sin(yaw)
    pts = []
    for sl, sw in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        dl, dw = 0.5 * l * sl, 0.5 * w * sw
        pts.append((x + c * dl - s * dw, y + s * dl + c * dw))
    return Polygon(pts)


def shapely_iou(a, b) -> float:
    pa, pb = polygon(a), polygon(b)
    inter = pa.intersection(pb).area
    union = pa.area + pb.area - inter
    return inter / union if union > 0 else 0.0


def aabb_iou(a, b) -> float:
    """BEV IoU of two yaw-0 boxes from their extents (l along x, w along y)."""
    ix = min(a[0] + a[4] / 2, b[0] + b[4] / 2) - max(a[0] - a[4] / 2, b[0] - b[4] / 2)
    iy = min(a[1] + a[3] / 2, b[1] + b[3] / 2) - max(a[1] - a[3] / 2, b[1] - b[3] / 2)
    inter = max(ix, 0.0) * max(iy, 0.0)
    return inter / (a[3] * a[4] + b[3] * b[4] - inter)


# --- brute-force NMS (plain Python loops) ---------------------------------------------------
def _order(scores, valid):
    idx = [i for i in range(len(scores)) if valid[i]]
    return sorted(idx, key=lambda i: (-scores[i], i))


def _brute_keep(scores, valid, suppresses):
    """Greedy by score over the valid boxes: keep the best box not suppressed yet, which
    suppresses each later box ``j`` with ``suppresses(i, j)``."""
    n = len(scores)
    valid = [True] * n if valid is None else list(valid)
    suppressed = [False] * n
    keep = [False] * n
    order = _order(scores, valid)
    for k, i in enumerate(order):
        if suppressed[i]:
            continue
        keep[i] = True
        for j in order[k + 1 :]:
            if suppresses(i, j):
                suppressed[j] = True
    return keep


def brute_circle(boxes, scores, labels, radius_of, valid=None):
    """Greedy by score: a kept box suppresses later boxes of its class within the radius."""

    def within(i, j):
        r = radius_of(labels[i])
        d = math.hypot(boxes[i][0] - boxes[j][0], boxes[i][1] - boxes[j][1])
        return labels[j] == labels[i] and r >= 0 and d <= r

    return _brute_keep(scores, valid, within)


def brute_greedy(boxes, scores, labels, threshold, iou=shapely_iou, valid=None):
    """Greedy by score: a kept box suppresses later boxes of its class above the IoU."""

    def overlaps(i, j):
        return labels[j] == labels[i] and iou(boxes[i], boxes[j]) > threshold

    return _brute_keep(scores, valid, overlaps)


def brute_soft(boxes, scores, labels, sigma_of, threshold_of, iou=shapely_iou, valid=None):
    """Bodla et al.'s Gaussian Soft-NMS, per class: -> (keep, final scores)."""
    n = len(scores)
    valid = [True] * n if valid is None else list(valid)
    s = [float(v) for v in scores]
    remaining = [i for i in range(n) if valid[i] and s[i] >= threshold_of(labels[i])]
    kept = []
    while remaining:
        m = max(remaining, key=lambda i: (s[i], -i))
        remaining.remove(m)
        kept.append(m)
        for j in remaining:
            if labels[j] == labels[m]:
                s[j] *= math.exp(-(iou(boxes[m], boxes[j]) ** 2) / sigma_of(labels[m]))
        remaining = [j for j in remaining if s[j] >= threshold_of(labels[j])]
    keep = [i in kept for i in range(n)]
    return keep, s


# --- numpy implementation of the same rules (one sample) ------------------------------------
def _np_param(value, labels):
    value = np.asarray(value, dtype=np.float64)
    return np.broadcast_to(value, labels.shape) if value.ndim == 0 else value[labels]


def np_order(scores, valid):
    idx = np.flatnonzero(valid)
    return idx[np.lexsort((idx, -scores[idx]))]


def np_circle(boxes, scores, labels, radius, valid):
    r = _np_param(radius, labels)
    keep = np.zeros(len(scores), bool)
    alive = valid.copy()
    for i in np_order(scores, valid):
        if not alive[i]:
            continue
        keep[i] = True
        alive[i] = False
        if r[i] >= 0:
            d2 = (boxes[:, 0] - boxes[i, 0]) ** 2 + (boxes[:, 1] - boxes[i, 1]) ** 2
            alive &= ~((labels == labels[i]) & (d2 <= r[i] ** 2))
    return keep


def np_soft(boxes, scores, labels, sigma, threshold, valid, iou_fn=tracker_geometry.iou_bev):
    sig, thr = _np_param(sigma, labels), _np_param(threshold, labels)
    s = scores.astype(np.float64).copy()
    overlap = iou_fn(boxes[:, :7], boxes[:, :7]) * (labels[:, None] == labels[None, :])
    selected = np.zeros(len(s), bool)
    while True:
        cand = ~selected & valid & (s >= thr)
        if not cand.any():
            break
        i = int(np.argmax(np.where(cand, s, -np.inf)))
        selected[i] = True
        s = np.where(~selected, s * np.exp(-(overlap[i] ** 2) / sig[i]), s)
    return selected & (s >= thr), s


def np_hierarchical(boxes, scores, labels, radius, sigma, threshold, valid):
    thr = _np_param(threshold, labels)
    ok = valid & (scores >= thr)
    alive = np_circle(boxes, scores, labels, radius, ok)
    return np_soft(boxes, scores, labels, sigma, threshold, alive)


# --- losses ---------------------------------------------------------------------------------
def ciou_2d(p, g, eps=1e-7):
    """Textbook CIoU loss of two (x1, y1, x2, y2) boxes (floats)."""
    ix = max(0.0, min(p[2], g[2]) - max(p[0], g[0]))
    iy = max(0.0, min(p[3], g[3]) - max(p[1], g[1]))
    inter = ix * iy
    wp, hp, wg, hg = p[2] - p[0], p[3] - p[1], g[2] - g[0], g[3] - g[1]
    iou = inter / (wp * hp + wg * hg - inter + eps)
    cw = max(p[2], g[2]) - min(p[0], g[0])
    ch = max(p[3], g[3]) - min(p[1], g[1])
    rho2 = ((p[0] + p[2]) / 2 - (g[0] + g[2]) / 2) ** 2 + (
        (p[1] + p[3]) / 2 - (g[1] + g[3]) / 2
    ) ** 2
    v = 4 / math.pi**2 * (math.atan(wg / hg) - math.atan(wp / hp)) ** 2
    alpha = v / (1 - iou + v + eps)
    return 1 - iou + rho2 / (cw * cw + ch * ch + eps) + alpha * v


def ciou_3d_axis_aligned(p, g, eps=1e-7):
    """CIoU loss of two yaw-0 box7 rows from their extents: 3D IoU of the boxes, centre
    distance over the enclosing box's space diagonal, the mean of the l/w and l/h terms."""
    lo_p = [p[0] - p[4] / 2, p[1] - p[3] / 2, p[2] - p[5] / 2]
    hi_p = [p[0] + p[4] / 2, p[1] + p[3] / 2, p[2] + p[5] / 2]
    lo_g = [g[0] - g[4] / 2, g[1] - g[3] / 2, g[2] - g[5] / 2]
    hi_g = [g[0] + g[4] / 2, g[1] + g[3] / 2, g[2] + g[5] / 2]
    inter = 1.0
    diag2 = 0.0
    for k in range(3):
        inter *= max(0.0, min(hi_p[k], hi_g[k]) - max(lo_p[k], lo_g[k]))
        diag2 += (max(hi_p[k], hi_g[k]) - min(lo_p[k], lo_g[k])) ** 2
    vol_p, vol_g = p[3] * p[4] * p[5], g[3] * g[4] * g[5]
    iou = inter / (vol_p + vol_g - inter + eps)
    rho2 = sum((p[k] - g[k]) ** 2 for k in range(3))
    k4 = 4 / math.pi**2
    v_bev = k4 * (math.atan(g[4] / g[3]) - math.atan(p[4] / p[3])) ** 2
    v_side = k4 * (math.atan(g[4] / g[5]) - math.atan(p[4] / p[5])) ** 2
    v = 0.5 * (v_bev + v_side)
    alpha = v / (1 - iou + v + eps)
    return 1 - iou + rho2 / (diag2 + eps) + alpha * v


def qfl(logit: float, y: float, beta: float = 2.0) -> float:
    """Quality Focal Loss of one logit and one soft target, from its definition."""
    s = 1.0 / (1.0 + math.exp(-logit))
    return -(abs(y - s) ** beta) * ((1 - y) * math.log(1 - s) + y * math.log(s))
