"""Similarity metrics by name, and (M, N) similarity matrices with class masks and gates.

``similarity(name, a7, b7, ...)`` returns an (M, N) matrix where larger means more alike and
``1 - similarity`` is a cost: overlaps are used as they are (IoU in [0, 1], GIoU in [-1, 1]),
a distance d (m) becomes ``1 - d`` (so the cost is d itself). Pairs that are masked or gated
out are never computed; they get the metric's ``floor`` (0 for IoU, -1 for GIoU, -inf for
distances, i.e. cost 1, 2 and inf).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from easypoly import _numba
from easypoly.errors import InputError
from easypoly.geometry import _kernels, overlap
from easypoly.geometry.corners import as_box7
from easypoly.geometry.gating import candidate_pairs

__all__ = [
    "Metric",
    "METRICS",
    "register_metric",
    "get_metric",
    "pair_values",
    "pair_similarity",
    "similarity",
]

PairFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Metric:
    """A registered pair metric.

    ``numpy_pairs(a7, b7, ia, ib) -> (K,)`` gives the natural value (vectorised numpy);
    ``code`` >= 0 names the scalar twin in the numba kernels (-1: none). ``kind`` says whether
    it is an overlap (larger = more alike; similarity = value) or a distance in m (smaller =
    more alike; similarity = 1 - value); ``floor`` is the similarity of pairs not computed.
    """

    name: str
    numpy_pairs: PairFn
    kind: Literal["overlap", "distance"]
    floor: float
    code: int = -1

    def pairs(
        self, a7: np.ndarray, b7: np.ndarray, ia: np.ndarray, ib: np.ndarray, backend=None
    ) -> np.ndarray:
        """(K,) natural values of the pairs; ``backend`` "numba", "numpy" or None (auto)."""
        if backend is None:
            backend = "numba" if self.code >= 0 and _numba.enabled() else "numpy"
        if backend == "numba":
            return overlap.pairs_kernel(self.code, a7, b7, ia, ib)
        return self.numpy_pairs(a7, b7, ia, ib)

    @property
    def is_distance(self) -> bool:
        return self.kind == "distance"

    def to_similarity(self, values: np.ndarray) -> np.ndarray:
        """Similarity (larger = more alike) of natural values."""
        return 1.0 - values if self.is_distance else values


METRICS: dict[str, Metric] = {}


def register_metric(metric: Metric) -> Metric:
    """Add ``metric`` to :data:`METRICS` (a name can be registered once)."""
    if metric.name in METRICS:
        raise ValueError(f"similarity metric {metric.name!r} is already registered")
    METRICS[metric.name] = metric
    return metric


for _name, _fn, _kind, _floor, _code in (
    ("iou_bev", overlap.pairs_iou_bev, "overlap", 0.0, _kernels.IOU_BEV),
    ("iou_3d", overlap.pairs_iou_3d, "overlap", 0.0, _kernels.IOU_3D),
    ("giou_bev", overlap.pairs_giou_bev, "overlap", -1.0, _kernels.GIOU_BEV),
    ("giou_3d", overlap.pairs_giou_3d, "overlap", -1.0, _kernels.GIOU_3D),
    ("a_iou_bev", overlap.pairs_a_iou_bev, "overlap", 0.0, _kernels.A_IOU_BEV),
    ("a_giou_bev", overlap.pairs_a_giou_bev, "overlap", -1.0, _kernels.A_GIOU_BEV),
    ("a_giou_3d", overlap.pairs_a_giou_3d, "overlap", -1.0, _kernels.A_GIOU_3D),
    ("d_eucl", overlap.pairs_d_eucl, "distance", -np.inf, _kernels.D_EUCL),
    ("d_center", overlap.pairs_d_center, "distance", -np.inf, _kernels.D_CENTER),
    ("d_center_3d", overlap.pairs_d_center_3d, "distance", -np.inf, _kernels.D_CENTER_3D),
):
    register_metric(Metric(_name, _fn, _kind, _floor, _code))


def get_metric(name: str) -> Metric:
    """The registered metric ``name``; :class:`InputError` naming the known ones otherwise."""
    try:
        return METRICS[name]
    except (KeyError, TypeError):
        raise InputError(
            f"unknown similarity metric {name!r}; known metrics: {', '.join(METRICS)}"
        ) from None


def pair_values(
    metric: str, a7: np.ndarray, b7: np.ndarray, ia, ib, backend: str | None = None
) -> np.ndarray:
    """(K,) natural values (overlap ratio or distance in m) of the pairs ``(a7[ia], b7[ib])``.

    ``backend``: "numba", "numpy" or None (numba when enabled and the metric has a kernel).
    """
    a, b = as_box7(a7, "a7"), as_box7(b7, "b7")
    ia = np.asarray(ia, dtype=np.int64)
    ib = np.asarray(ib, dtype=np.int64)
    if ia.size == 0:
        return np.zeros(0)
    return get_metric(metric).pairs(a, b, ia, ib, backend)


def pair_similarity(
    metric: str, a7: np.ndarray, b7: np.ndarray, ia, ib, backend: str | None = None
) -> np.ndarray:
    """(K,) similarities of the pairs ``(a7[ia], b7[ib])``."""
    return get_metric(metric).to_similarity(pair_values(metric, a7, b7, ia, ib, backend))


def similarity(
    metric: str,
    a7: np.ndarray,
    b7: np.ndarray,
    valid: np.ndarray | None = None,
    *,
    labels_a: np.ndarray | None = None,
    labels_b: np.ndarray | None = None,
    max_dist: float | None = None,
    backend: str | None = None,
) -> np.ndarray:
    """(M, N) similarity matrix between boxes a7 (M, 7) and b7 (N, 7).

    Only pairs allowed by ``valid`` ((M, N) bool), by equal labels (``labels_a``/``labels_b``
    class ids) and by the BEV centre-distance gate ``max_dist`` (m) are computed; the others
    are set to the metric's floor. ``backend``: see :func:`pair_values`.
    """
    m = get_metric(metric)
    a, b = as_box7(a7, "a7"), as_box7(b7, "b7")
    out = np.full((a.shape[0], b.shape[0]), m.floor)
    ia, ib = candidate_pairs(
        a, b, max_dist=max_dist, valid=valid, labels_a=labels_a, labels_b=labels_b
    )
    if ia.size:
        out[ia, ib] = m.to_similarity(m.pairs(a, b, ia, ib, backend))
    return out
