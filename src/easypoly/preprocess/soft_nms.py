"""Circle NMS, Gaussian Soft-NMS and CNMSMM's hierarchical NMS as tracker pre-processing.

The numpy / numba twin of the torch :mod:`easypoly.detect.nms`, with the same rules:

- **Classes**: boxes interact only with boxes of their own class. **Order**: by score, highest
  first; equal scores: lower index first.
- **Circle NMS** (CenterPoint's): walk the order; a box not yet suppressed is kept and
  suppresses every later box of its class whose BEV centre distance d satisfies
  ``d <= radius`` (m; d^2 <= radius^2). A negative radius turns it off for the class; radius 0
  still merges boxes with the very same centre.
- **Gaussian Soft-NMS** (Bodla et al. 2017): repeat: among the boxes not yet selected whose
  current score is ``>= threshold``, select the one with the highest current score (ties: lower
  index) and multiply the current score of every other unselected box of its class by
  ``exp(-IoU^2 / sigma)`` (rotated BEV IoU of the boxes enlarged by the class's ``scale``, 1
  unless given). Kept: the selected boxes, with their final scores (never raised).
- **Hierarchical NMS**: the score threshold, then Circle NMS, then Soft-NMS on its survivors.

Classes without a value are left alone: no radius, no Circle NMS; no sigma, no decay; no
threshold, none. Unlike the greedy NMS of :mod:`easypoly.preprocess.nms`, no fixed
centre-distance gate limits the pairs: Circle NMS compares the pairs up to the radius apart and
Soft-NMS every pair whose circumscribed circles meet (all pairs with IoU > 0), so the result is
that of the unpruned rules.

Soft-NMS runs as a lazy max-heap in one kernel (numba; plain Python when numba is off) or, with
``backend="numpy"``, in vectorised rounds: each round selects every candidate that comes first
among the candidates overlapping it and decays their neighbours (the rounds of
:mod:`easypoly.detect.nms`; the same selections, scores equal up to the rounding order of the
decay products).
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping

import numpy as np

from easypoly import _numba
from easypoly._numba import njit
from easypoly.boxes import Box7, Boxes
from easypoly.geometry.gating import candidate_pairs
from easypoly.geometry.registry import get_metric
from easypoly.preprocess._classes import per_class_array
from easypoly.preprocess.nms import greedy_suppress

__all__ = ["CircleNMS", "SoftNMS", "circle_alive", "soft_decay", "soft_kernel"]

#: relative and absolute slack (m) of the pair gates; the pairs are then filtered exactly
_SLACK = 1e-6

PerClass = Mapping[str, float] | float


def _same_class_pairs(xy: np.ndarray, label: np.ndarray, reach: float) -> tuple[np.ndarray, ...]:
    """(ia, ib) int64, ia < ib: the same-class pairs with BEV centre distance <= about
    ``reach`` (m; a little more, never less; inf: every same-class pair)."""
    gate = None if not np.isfinite(reach) else reach * (1.0 + _SLACK) + _SLACK
    ia, ib = candidate_pairs(xy, xy, max_dist=gate, labels_a=label, labels_b=label)
    upper = ia < ib
    return ia[upper], ib[upper]


def _rank(score: np.ndarray) -> np.ndarray:
    """(N,) position of each box in the order: score descending, ties lower index first."""
    order = np.argsort(-score, kind="stable")
    rank = np.empty(score.size, dtype=np.int64)
    rank[order] = np.arange(score.size)
    return rank


def circle_alive(
    b7: np.ndarray, label: np.ndarray, score: np.ndarray, radius: np.ndarray, alive: np.ndarray
) -> None:
    """Circle NMS among the ``alive`` boxes: clear ``alive`` (N,) bool, in place, for every box
    suppressed. ``b7`` (N, 7+) boxes (m), ``label`` (N,) class ids, ``score`` (N,),
    ``radius`` (n_classes,) m, negative or NaN: off."""
    sub = np.flatnonzero(alive & (radius[label] >= 0.0))
    if sub.size < 2:
        return
    lab = label[sub]
    xy = np.ascontiguousarray(b7[sub, Box7.ALL])
    ia, ib = _same_class_pairs(xy, lab, float(radius[lab].max()))
    dx = xy[ia, 0] - xy[ib, 0]
    dy = xy[ia, 1] - xy[ib, 1]
    r = radius[lab[ia]]
    near = dx * dx + dy * dy <= r * r
    ia, ib = ia[near], ib[near]
    rank = _rank(score[sub])
    a_first = rank[ia] < rank[ib]
    src = np.where(a_first, ia, ib)
    dst = np.where(a_first, ib, ia)
    by_rank = np.argsort(rank[src], kind="stable")
    alive_sub = np.ones(sub.size, dtype=bool)
    greedy_suppress(src[by_rank], dst[by_rank], alive_sub)
    alive[sub] = alive_sub


@njit(boundscheck=False)
def soft_kernel(cur, thr, indptr, nbr, factor, selected) -> None:
    """Sequential Gaussian Soft-NMS with a lazy max-heap of (score, -index).

    ``cur`` (N,) scores, decayed in place; ``thr`` (N,) each box's threshold; the decay graph in
    CSR form: box i's neighbours ``nbr[indptr[i]:indptr[i + 1]]`` and the factors by which
    selecting i multiplies their scores, ``factor[...]``. ``selected`` (N,) bool, set in place.
    A heap entry is stale once its box is selected or its score has been lowered since.
    """
    heap = [(-cur[i], i) for i in range(cur.shape[0]) if cur[i] >= thr[i]]
    heapq.heapify(heap)
    while len(heap) > 0:
        neg, i = heapq.heappop(heap)
        if selected[i] or -neg != cur[i]:
            continue
        selected[i] = True
        for e in range(indptr[i], indptr[i + 1]):
            j = nbr[e]
            if not selected[j] and cur[j] >= thr[j]:
                cur[j] *= factor[e]
                if cur[j] >= thr[j]:
                    heapq.heappush(heap, (-cur[j], j))


def _soft_rounds(cur, thr, a, b, factor, selected) -> None:
    """numpy twin of :func:`soft_kernel` in rounds, over the directed edges ``a -> b`` (both
    directions of every pair): each round selects every candidate that no adjacent candidate
    comes before, then decays its unselected neighbours."""
    cand = cur >= thr
    while cand.any():
        ca, cb = cur[a], cur[b]
        wins = cand[a] & cand[b] & ((ca > cb) | ((ca == cb) & (a < b)))
        beaten = np.zeros(cur.size, dtype=bool)
        beaten[b[wins]] = True
        pick = cand & ~beaten
        selected |= pick
        hit = pick[a] & cand[b] & ~selected[b]
        decay = np.ones(cur.size)
        np.multiply.at(decay, b[hit], factor[hit])
        cur *= decay
        cand &= ~selected & (cur >= thr)


def soft_decay(
    b7: np.ndarray,
    label: np.ndarray,
    score: np.ndarray,
    sigma: np.ndarray,
    threshold: np.ndarray,
    alive: np.ndarray,
    backend: str = "numba",
) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian Soft-NMS among the ``alive`` boxes -> (selected (N,) bool, final scores (N,)).

    ``b7`` (N, 7+) boxes as compared (m, rad), ``label`` (N,) class ids, ``score`` (N,);
    ``sigma`` and ``threshold`` (n_classes,): NaN sigma = no decay, -inf threshold = none.
    Boxes not alive keep their score and are never selected. ``backend``: "numba" (the heap
    kernel) or "numpy" (rounds).
    """
    cur = np.array(score, dtype=np.float64)
    selected = np.zeros(cur.size, dtype=bool)
    sub = np.flatnonzero(alive & (cur >= threshold[label]))
    lab = label[sub]
    box = np.ascontiguousarray(b7[sub, Box7.ALL], dtype=np.float64)
    cur_sub, thr_sub = cur[sub], threshold[lab]
    decays = ~np.isnan(sigma[lab])
    ia = ib = np.zeros(0, dtype=np.int64)
    factor = np.zeros(0)
    if int(decays.sum()) >= 2:
        half_diag = 0.5 * np.hypot(box[:, Box7.W], box[:, Box7.L])
        members = np.flatnonzero(decays)
        ia, ib = _same_class_pairs(box[members], lab[members], 2.0 * half_diag[members].max())
        ia, ib = members[ia], members[ib]
        dx = box[ia, 0] - box[ib, 0]
        dy = box[ia, 1] - box[ib, 1]
        reach = (half_diag[ia] + half_diag[ib]) * (1.0 + _SLACK)
        meet = dx * dx + dy * dy <= reach * reach
        ia, ib = ia[meet], ib[meet]
    if ia.size:
        iou = get_metric("iou_bev").pairs(box, box, ia, ib, backend=backend)
        overlap = iou > 0.0
        ia, ib, iou = ia[overlap], ib[overlap], iou[overlap]
        factor = np.exp(-(iou * iou) / sigma[lab[ia]])
    a = np.concatenate([ia, ib])
    b = np.concatenate([ib, ia])
    f = np.concatenate([factor, factor])
    sel_sub = np.zeros(sub.size, dtype=bool)
    if backend == "numba":
        order = np.argsort(a, kind="stable")
        indptr = np.zeros(sub.size + 1, dtype=np.int64)
        np.cumsum(np.bincount(a, minlength=sub.size), out=indptr[1:])
        soft_kernel(cur_sub, thr_sub, indptr, b[order], f[order], sel_sub)
    else:
        _soft_rounds(cur_sub, thr_sub, a, b, f, sel_sub)
    cur[sub] = cur_sub
    selected[sub] = sel_sub
    return selected, cur


def _backend(backend: str | None) -> str:
    if backend is None:
        return "numba" if _numba.enabled() else "numpy"
    if backend not in ("numba", "numpy"):
        raise ValueError(f"backend must be 'numba', 'numpy' or None, got {backend!r}")
    return backend


class CircleNMS:
    """Class-wise Circle NMS (CenterPoint's): ``radius`` in m, one value for all classes or
    class name -> value (negative: off; classes not listed are not suppressed)."""

    __slots__ = ("radius", "_radius")

    def __init__(self, radius: PerClass) -> None:
        self.radius = dict(radius) if isinstance(radius, Mapping) else float(radius)
        self._radius = per_class_array(self.radius, -np.inf, "radius")

    def __repr__(self) -> str:
        return f"CircleNMS(radius={self.radius!r})"

    def keep(self, boxes: Boxes) -> np.ndarray:
        """Ascending int64 indices of the boxes that survive."""
        alive = np.ones(len(boxes), dtype=bool)
        circle_alive(boxes.box7(), boxes.label, boxes.score, self._radius, alive)
        return np.flatnonzero(alive)

    def select(self, boxes: Boxes) -> tuple[np.ndarray, None]:
        """Kept indices (as :meth:`keep`) and None: Circle NMS leaves scores as they are."""
        return self.keep(boxes), None

    def __call__(self, boxes: Boxes) -> Boxes:
        """The surviving boxes, in their original order."""
        return boxes.take(self.keep(boxes))


class SoftNMS:
    """Class-wise Gaussian Soft-NMS; with ``radius``, CNMSMM's hierarchical NMS (threshold,
    Circle NMS, Soft-NMS).

    ``sigma`` (> 0) and ``threshold`` (score): one value for all classes or class name ->
    value; ``scale``: class name -> factor on w, l, h before the IoU (missing: 1);
    ``radius``: Circle NMS radius in m as for :class:`CircleNMS` (None: plain Soft-NMS).
    """

    __slots__ = ("sigma", "threshold", "scale", "radius", "_sigma", "_thr", "_scale", "_radius")

    def __init__(
        self,
        sigma: PerClass = 0.5,
        threshold: PerClass = 0.0,
        scale: Mapping[str, float] | None = None,
        radius: PerClass | None = None,
    ) -> None:
        self.sigma = dict(sigma) if isinstance(sigma, Mapping) else float(sigma)
        self.threshold = dict(threshold) if isinstance(threshold, Mapping) else float(threshold)
        self.scale = dict(scale or {})
        self._sigma = per_class_array(self.sigma, np.nan, "sigma")
        if np.any(self._sigma <= 0.0):
            raise ValueError(f"sigma must be > 0, got {self.sigma}")
        self._thr = per_class_array(self.threshold, -np.inf, "threshold")
        if np.any(np.isnan(self._thr)):
            raise ValueError(f"threshold must not be NaN, got {self.threshold}")
        self._scale = per_class_array(self.scale, 1.0, "scale")
        if np.any(~(self._scale > 0.0)):
            raise ValueError(f"scale factors must be > 0, got {self.scale}")
        self.radius = None
        self._radius = None
        if radius is not None:
            self.radius = dict(radius) if isinstance(radius, Mapping) else float(radius)
            self._radius = per_class_array(self.radius, -np.inf, "radius")

    def __repr__(self) -> str:
        return (
            f"SoftNMS(sigma={self.sigma!r}, threshold={self.threshold!r}, "
            f"scale={self.scale!r}, radius={self.radius!r})"
        )

    def select(self, boxes: Boxes, backend: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Kept indices (ascending int64 into ``boxes``) and their final scores (K,) float64.

        ``backend``: "numba" (heap kernel; plain Python when numba is off), "numpy" (rounds)
        or None: numba if enabled.
        """
        backend = _backend(backend)
        b7, label, score = boxes.box7(), boxes.label, boxes.score
        alive = score >= self._thr[label]
        if self._radius is not None:
            circle_alive(b7, label, score, self._radius, alive)
        b7[:, Box7.SIZE] *= self._scale[label][:, None]
        selected, cur = soft_decay(b7, label, score, self._sigma, self._thr, alive, backend)
        keep = np.flatnonzero(selected)
        return keep, cur[keep]

    def keep(self, boxes: Boxes, backend: str | None = None) -> np.ndarray:
        """Ascending int64 indices of the boxes kept (see :meth:`select`)."""
        return self.select(boxes, backend)[0]

    def __call__(self, boxes: Boxes) -> Boxes:
        """The kept boxes, in their original order, with their final scores."""
        keep, scores = self.select(boxes)
        return boxes.take(keep).replace(score=scores)
