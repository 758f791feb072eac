"""The association of one frame: stage 1, then stage 2 and the low-score stage on what is left.

Stage 1 pairs the detections that passed the score filter (the first ``n_high`` rows) with
every track; stage 2 (optional) re-associates the detections and tracks stage 1 left, with
its own metric, threshold and matcher; the low-score stage (optional, BYTE-like) offers the
kept low-score detections (rows ``n_high ..``) to the tracks still unmatched.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from easypoly.association.cost import AssociationStage

__all__ = ["Cascade", "CascadeResult"]


@dataclass(frozen=True, slots=True)
class CascadeResult:
    """Matched detection rows and track rows (M,) each, and the clock's seconds spent on the
    costs (from ``start``, see :meth:`Cascade.__call__`) and on the matchers."""

    det: np.ndarray
    trk: np.ndarray
    cost_seconds: float
    match_seconds: float


@dataclass(frozen=True, eq=False)
class Cascade:
    """Stage 1, optional stage 2 and optional low-score stage (see the module docstring)."""

    first: AssociationStage
    second: AssociationStage | None = None
    low: AssociationStage | None = None

    def __call__(
        self,
        det7: np.ndarray,
        det_label: np.ndarray,
        n_high: int,
        trk7: np.ndarray,
        trk_label: np.ndarray,
        clock: Callable[[], float],
        start: float,
    ) -> CascadeResult:
        """Associate detections (D, 7) with class ids (D,), the first ``n_high`` of them above
        the score filter, with tracks (T, 7) with class ids (T,). ``clock`` times the parts;
        ``start`` is its reading when the cost timing began (the caller's track boxes count)."""
        n_det, n_trk = det7.shape[0], trk7.shape[0]
        high_label = det_label[:n_high]
        pairs = self.first.costs(det7[:n_high], trk7, high_label, trk_label)
        t0 = clock()
        m_det, m_trk = self.first.match(pairs, high_label, (n_high, n_trk))
        t_cost = t0 - start
        t_match = clock() - t0
        later = []  # stage 2: what stage 1 left; low-score stage: the kept low-score detections
        if self.second is not None and m_det.size < min(n_high, n_trk):
            free_d = np.ones(n_high, dtype=bool)
            free_d[m_det] = False
            later.append((self.second, np.flatnonzero(free_d)))
        if self.low is not None and n_high < n_det:
            later.append((self.low, np.arange(n_high, n_det)))
        for stage, ud in later:
            if m_trk.size == n_trk:
                break
            t1 = clock()
            free_t = np.ones(n_trk, dtype=bool)
            free_t[m_trk] = False
            ut = np.flatnonzero(free_t)
            ud_label = det_label[ud]
            pairs = stage.costs(det7[ud], trk7[ut], ud_label, trk_label[ut])
            t2 = clock()
            d2, k2 = stage.match(pairs, ud_label, (ud.size, ut.size))
            m_det = np.concatenate([m_det, ud[d2]])
            m_trk = np.concatenate([m_trk, ut[k2]])
            t_cost += t2 - t1
            t_match += clock() - t2
        return CascadeResult(m_det, m_trk, t_cost, t_match)
