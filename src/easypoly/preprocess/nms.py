"""Class-wise greedy NMS and Scale-NMS with a per-class metric, threshold and scale factor.

Boxes are visited in descending score (ties: lower index first); a kept box suppresses every
later box of its class that *conflicts* with it. For an overlap metric (IoU/GIoU family) a
pair conflicts when the overlap is > the threshold; for a distance metric (``d_eucl``,
``d_center``, in m) when the distance is < the threshold. Boxes of different classes never
suppress each other, and pairs whose BEV centres are more than ``max_dist`` apart are never
compared (Fast-Poly: 5 m). Scale-NMS: before comparing, each box's size (w, l, h) is multiplied
by its class's scale factor, so that small objects (pedestrians, bicycles) overlap at all.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from easypoly import _numba
from easypoly._numba import njit
from easypoly.boxes import Box7, Boxes
from easypoly.classes import CLASS_ID
from easypoly.geometry import _kernels
from easypoly.geometry.gating import candidate_pairs
from easypoly.geometry.registry import get_metric
from easypoly.preprocess._classes import check_class_names, per_class_array

__all__ = ["NMS", "nms", "greedy_suppress", "warmup"]


@njit(boundscheck=False)
def greedy_suppress(src: np.ndarray, dst: np.ndarray, alive: np.ndarray) -> None:
    """Greedy suppression over conflict edges ``src[e] -> dst[e]`` (int64 box indices).

    ``src`` outranks ``dst`` (higher score) and the edges are sorted by the rank of ``src``, so
    a box's fate is settled before its own edges are read: ``alive[dst] = False`` whenever
    ``alive[src]``. ``alive`` (N,) bool is updated in place.
    """
    for e in range(src.shape[0]):
        if alive[src[e]]:
            alive[dst[e]] = False


class NMS:
    """Class-wise greedy NMS (Scale-NMS when some scale factor is not 1).

    ``metric``: a registered metric name for all classes, or class name -> metric name.
    ``threshold``: one value for all classes, or class name -> value (overlap ratio, or m for
    distance metrics). Classes that lack a metric or a threshold are not suppressed.
    ``scale``: class name -> size factor (missing: 1). ``max_dist``: centre-distance gate in m
    (None: compare every same-class pair).
    """

    __slots__ = (
        "metric",
        "threshold",
        "scale",
        "max_dist",
        "_metrics",
        "_metric_idx",
        "_thr",
        "_scale",
        "_active",
        "_code_of",
        "_dist_of",
        "_kernel_ok",
    )

    def __init__(
        self,
        metric: Mapping[str, str] | str = "iou_bev",
        threshold: Mapping[str, float] | float = 0.08,
        scale: Mapping[str, float] | None = None,
        max_dist: float | None = 5.0,
    ) -> None:
        self.metric = metric if isinstance(metric, str) else dict(metric)
        self.threshold = threshold if not isinstance(threshold, Mapping) else dict(threshold)
        self.scale = dict(scale or {})
        self.max_dist = None if max_dist is None else float(max_dist)
        if isinstance(self.metric, str):
            names = {name: self.metric for name in CLASS_ID}
        else:
            check_class_names(self.metric, "metric")
            names = self.metric
        self._metrics = tuple(get_metric(m) for m in sorted(set(names.values())))
        position = {m.name: i for i, m in enumerate(self._metrics)}
        self._metric_idx = np.full(len(CLASS_ID), -1, dtype=np.int64)
        for c, m in names.items():
            self._metric_idx[CLASS_ID[c]] = position[m]
        self._thr = per_class_array(self.threshold, np.nan, "threshold")
        self._scale = per_class_array(self.scale, 1.0, "scale")
        if np.any(self._scale <= 0.0):
            raise ValueError(f"scale factors must be > 0, got {self.scale}")
        self._active = (self._metric_idx >= 0) & ~np.isnan(self._thr)
        codes = np.array([m.code for m in self._metrics] + [-1], dtype=np.int64)
        dists = np.array([m.is_distance for m in self._metrics] + [False])
        self._code_of = np.where(self._active, codes[self._metric_idx], -1)
        self._dist_of = dists[self._metric_idx]
        self._kernel_ok = bool(np.all(self._code_of[self._active] >= 0))

    def __repr__(self) -> str:
        return (
            f"NMS(metric={self.metric!r}, threshold={self.threshold!r}, "
            f"scale={self.scale!r}, max_dist={self.max_dist!r})"
        )

    def keep(self, boxes: Boxes, backend: str | None = None) -> np.ndarray:
        """Ascending int64 indices of the boxes that survive.

        ``backend``: "numba" (one fused kernel; plain Python when numba is off), "numpy"
        (gated pairs, vectorised metrics, then the greedy pass), or None: numba if enabled.
        """
        if backend is None:
            backend = "numba" if self._kernel_ok and _numba.enabled() else "numpy"
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend must be 'numba', 'numpy' or None, got {backend!r}")
        if backend == "numba" and not self._kernel_ok:
            raise ValueError("backend 'numba' needs metrics with a kernel (Metric.code >= 0)")
        if backend == "numba":
            return self._keep_kernel(boxes)
        label = boxes.label
        sub = np.flatnonzero(self._active[label])
        alive = np.ones(len(boxes), dtype=bool)
        if sub.size < 2:
            return np.flatnonzero(alive)
        lab = label[sub]
        b7 = boxes.box7()[sub]
        b7[:, Box7.SIZE] *= self._scale[lab][:, None]
        alive[sub] = self._alive_numpy(b7, lab, boxes.score[sub])
        return np.flatnonzero(alive)

    def _keep_kernel(self, boxes: Boxes) -> np.ndarray:
        """:meth:`keep` by the fused kernel (order, packing and suppression in one call)."""
        yaw = boxes.yaw
        alive = np.ones(yaw.shape[0], dtype=bool)
        gate = np.inf if self.max_dist is None else self.max_dist * self.max_dist
        _kernels.nms_kernel(
            np.ascontiguousarray(boxes.center),
            np.ascontiguousarray(boxes.size),
            yaw,
            np.cos(yaw),
            np.sin(yaw),
            boxes.label,
            boxes.score,
            self._code_of,
            self._thr,
            self._dist_of,
            self._scale,
            gate,
            alive,
        )
        return np.flatnonzero(alive)

    def _alive_numpy(self, b7: np.ndarray, lab: np.ndarray, score: np.ndarray) -> np.ndarray:
        alive = np.ones(lab.size, dtype=bool)
        ia, ib = candidate_pairs(b7, b7, max_dist=self.max_dist, labels_a=lab, labels_b=lab)
        upper = ia < ib
        ia, ib = ia[upper], ib[upper]
        if ia.size == 0:
            return alive
        conflict = np.zeros(ia.size, dtype=bool)
        pair_metric = self._metric_idx[lab[ia]]
        pair_thr = self._thr[lab[ia]]
        for mi in np.unique(pair_metric):
            metric = self._metrics[mi]
            sel = np.flatnonzero(pair_metric == mi)
            values = metric.pairs(b7, b7, ia[sel], ib[sel], backend="numpy")
            thr = pair_thr[sel]
            conflict[sel] = values < thr if metric.is_distance else values > thr
        ia, ib = ia[conflict], ib[conflict]
        order = np.argsort(-score, kind="stable")
        rank = np.empty(lab.size, dtype=np.int64)
        rank[order] = np.arange(lab.size)
        a_first = rank[ia] < rank[ib]
        src = np.where(a_first, ia, ib)
        dst = np.where(a_first, ib, ia)
        by_rank = np.argsort(rank[src], kind="stable")
        greedy_suppress(src[by_rank], dst[by_rank], alive)
        return alive

    def select(self, boxes: Boxes) -> tuple[np.ndarray, np.ndarray | None]:
        """Kept indices (ascending int64 into ``boxes``, as :meth:`keep`) and the kept boxes'
        new scores, (K,) float64, or None when scores are unchanged (greedy and Scale-NMS)."""
        return self.keep(boxes), None

    def __call__(self, boxes: Boxes) -> Boxes:
        """The surviving boxes, in their original order."""
        return boxes.take(self.keep(boxes))


def nms(
    boxes: Boxes,
    metric: Mapping[str, str] | str = "iou_bev",
    threshold: Mapping[str, float] | float = 0.08,
    scale: Mapping[str, float] | None = None,
    max_dist: float | None = 5.0,
) -> np.ndarray:
    """Ascending indices of the boxes kept by class-wise greedy (Scale-)NMS; see :class:`NMS`."""
    return NMS(metric, threshold, scale, max_dist).keep(boxes)


def warmup() -> dict[str, float]:
    """Compile (or load from cache) the geometry, NMS and Soft-NMS kernels; see geometry.warmup."""
    from easypoly.geometry import warmup as geometry_warmup

    geometry_warmup()
    boxes = Boxes.from_arrays(
        [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]], [[2.0, 4.0, 1.5]] * 2, [0.0, 0.1], score=[0.9, 0.8]
    )
    for metric in ("iou_bev", "d_center"):
        sup = NMS(metric, 0.5)
        sup.keep(boxes)
        if _numba.enabled():
            sup.keep(boxes, backend="numpy")
    from easypoly.preprocess.soft_nms import SoftNMS

    SoftNMS(0.5, 0.0, radius=0.1).select(boxes)
    return dict(_numba.compile_seconds)
