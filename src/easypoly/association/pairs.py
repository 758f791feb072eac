"""Matchers on sparse candidate pairs: the form in which the tracker's association calls them.

A pair matcher solves the (D, T) problem ``shape`` whose allowed pairs are the candidates
``ia`` (detection rows), ``ib`` (track columns), ``cost`` (K,) each (every other pair is
forbidden), with the largest cost each pair may have ``tau`` (K,) (its class's threshold) and
the class id of each pair ``group`` (K,) (classes never share a detection or a track, so
they are independent problems). It returns the matched (detection rows, track columns).

"hungarian" and "dto" solve on the pairs themselves
(:func:`~easypoly.association.solve.assign_pairs`, the solver of the dense
:func:`~easypoly.association.matchers.hungarian` and
:func:`~easypoly.association.matchers.dto_slice` too); any other registered matcher
(:data:`~easypoly.association.matchers.MATCHERS`) gets the dense (D, T) matrix of the pairs
within their threshold, ``inf`` elsewhere.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from easypoly.association.matchers import Matcher, get_matcher
from easypoly.association.solve import assign_pairs

__all__ = ["PAIR_MATCHERS", "DenseMatcher", "PairMatcher", "PerClassMatcher", "pair_matcher"]

#: ``(ia, ib, cost, tau, shape, group) -> (detection rows, track columns)``, see the module.
PairMatcher = Callable[
    [np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, int], np.ndarray],
    tuple[np.ndarray, np.ndarray],
]


def _allowed(cost: np.ndarray, tau: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.isfinite(cost) & (cost <= tau)


def hungarian_pairs(ia, ib, cost, tau, shape, group):
    """The optimal assignment over the pairs within their threshold (threshold in the solver)."""
    k = assign_pairs(ia, ib, cost, _allowed(cost, tau), shape, group)
    return ia[k], ib[k]


def dto_pairs(ia, ib, cost, tau, shape, group):
    """DTO (paper eq. 2-3): the optimal assignment of each class over its finite pairs, then the
    pairs above their class's threshold dropped."""
    k = assign_pairs(ia, ib, cost, np.isfinite(cost), shape, group)
    k = k[cost[k] <= tau[k]]
    return ia[k], ib[k]


@dataclass(frozen=True)
class DenseMatcher:
    """A dense matcher ``(cost (D, T), threshold) -> MatchResult`` as a pair matcher: the
    pairs within their threshold in a (D, T) matrix, ``inf`` elsewhere, threshold ``inf``."""

    matcher: Matcher

    def __call__(self, ia, ib, cost, tau, shape, group):
        allowed = _allowed(cost, tau)
        dense = np.full(shape, np.inf)
        dense[ia[allowed], ib[allowed]] = cost[allowed]
        result = self.matcher(dense, np.inf)
        return result.matches[:, 0], result.matches[:, 1]


@dataclass(frozen=True)
class PerClassMatcher:
    """Several pair matchers, each for the classes of its (n_classes,) bool mask: each solves
    the pairs of its classes (in the order given); the matches are concatenated."""

    parts: tuple[tuple[PairMatcher, np.ndarray], ...]

    def __call__(self, ia, ib, cost, tau, shape, group):
        rows, cols = [], []
        for matcher, of_class in self.parts:
            sel = np.flatnonzero(of_class[group])
            if sel.size:
                r, c = matcher(ia[sel], ib[sel], cost[sel], tau[sel], shape, group[sel])
                rows.append(r)
                cols.append(c)
        if not rows:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        return np.concatenate(rows), np.concatenate(cols)


#: Pair forms of the optimal matchers; other names are wrapped by :class:`DenseMatcher`.
PAIR_MATCHERS: dict[str, PairMatcher] = {"hungarian": hungarian_pairs, "dto": dto_pairs}


def pair_matcher(name: str) -> PairMatcher:
    """The pair form of the registered matcher ``name`` (``KeyError`` for an unknown one)."""
    if name in PAIR_MATCHERS:
        return PAIR_MATCHERS[name]
    return DenseMatcher(get_matcher(name))
