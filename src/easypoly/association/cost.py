"""One association stage: gated same-class pair costs from box geometry, then its matcher.

Costs are ``1 - similarity`` of a metric registered in :mod:`easypoly.geometry` (so [0, 1] for
IoU, [0, 2] for GIoU, metres for distances), per class; only pairs of the same class within
the stage's BEV centre-distance gate are candidates, every other pair may not pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.association.pairs import PairMatcher
from easypoly.geometry.gating import candidate_pairs

__all__ = ["AssociationStage", "Pairs"]

#: Candidate pairs: detection rows ``ia``, track rows ``ib`` and their costs, (K,) each.
Pairs = tuple[np.ndarray, np.ndarray, np.ndarray]

_EMPTY = np.zeros(0, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class AssociationStage:
    """Metric, threshold and matcher of one association stage, by class id.

    Attributes:
        metric_of_class: (n_classes,) int64, index into ``metrics`` of each class's metric.
        metrics: the distinct registered metrics (:func:`easypoly.geometry.registry.get_metric`).
        threshold: (n_classes,) float, the largest cost a pair of the class may have.
        gate: BEV centre distance (m) beyond which pairs are never compared.
        matcher: the pair matcher (:mod:`easypoly.association.pairs`).
    """

    metric_of_class: np.ndarray
    metrics: tuple
    threshold: np.ndarray
    gate: float
    matcher: PairMatcher

    def costs(
        self, det7: np.ndarray, trk7: np.ndarray, det_label: np.ndarray, trk_label: np.ndarray
    ) -> Pairs | None:
        """Same-class pairs of detections (D, 7) and tracks (T, 7) with class ids (D,), (T,)
        within the gate, and their costs ``1 - similarity``; None when there is none."""
        if det7.shape[0] == 0 or trk7.shape[0] == 0:
            return None
        ia, ib = candidate_pairs(
            det7, trk7, max_dist=self.gate, labels_a=det_label, labels_b=trk_label
        )
        if ia.size == 0:
            return None
        if len(self.metrics) == 1:
            metric = self.metrics[0]
            return ia, ib, 1.0 - metric.to_similarity(metric.pairs(det7, trk7, ia, ib))
        cost = np.empty(ia.size)
        which = self.metric_of_class[det_label[ia]]
        for i, metric in enumerate(self.metrics):
            sel = np.flatnonzero(which == i)
            if sel.size:
                a, b = ia[sel], ib[sel]
                cost[sel] = 1.0 - metric.to_similarity(metric.pairs(det7, trk7, a, b))
        return ia, ib, cost

    def match(
        self, pairs: Pairs | None, det_label: np.ndarray, shape: tuple[int, int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Matched ``(detection rows, track columns)`` of the (D, T) problem ``shape`` whose
        allowed pairs are ``pairs`` (every other pair is forbidden); ``det_label`` (D,).

        Cross-class pairs are never candidates, so the classes are independent sub-problems and
        one solve gives the union of the per-class solutions; each pair gets its class's
        threshold (for DTO it filters the optimal assignment, for the others it forbids pairs
        before solving).
        """
        if pairs is None:
            return _EMPTY, _EMPTY
        ia, ib, cost = pairs
        pair_class = det_label[ia]
        return self.matcher(ia, ib, cost, self.threshold[pair_class], shape, pair_class)
