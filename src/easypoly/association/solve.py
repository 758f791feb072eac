"""The one optimal-assignment path: sparse candidate pairs, solved by connected pieces.

Every optimal matcher (:func:`~easypoly.association.matchers.hungarian`,
:func:`~easypoly.association.matchers.dto_slice` and the tracker's association through
:mod:`easypoly.association.pairs`) ends in :func:`assign_pairs`.
"""

from __future__ import annotations

import os
from functools import cache

import numpy as np

from easypoly import _numba
from easypoly._numba import njit

__all__ = ["PARALLEL_MIN_ROWS", "assign_pairs"]


def assign_pairs(
    ia: np.ndarray,
    ib: np.ndarray,
    cost: np.ndarray,
    allowed: np.ndarray,
    shape: tuple[int, int],
    group: np.ndarray | None = None,
) -> np.ndarray:
    """Indices into the candidate pairs ``(ia, ib, cost)`` (K,) of the optimal assignment over
    the ``allowed`` (K,) ones: maximum cardinality, then minimum total cost, on the (D, T)
    problem ``shape`` whose other pairs are forbidden.

    A pair whose detection and track have no other allowed pair is a connected piece of its
    own and is always matched; only the rest goes to the solver, forbidden pairs at a finite
    sentinel larger than any difference in total allowed cost between two assignments (so the
    solver never trades an allowed pair for a forbidden one). ``group`` (K,), e.g. the class of
    each pair, splits the rest into independent problems (pairs of different groups never
    share a detection or a track), solved one by one, or on threads when two or more are
    large enough for that to pay (:data:`PARALLEL_MIN_ROWS`).
    """
    split = _split_kernel if _numba.enabled() else _split_numpy
    lone, work, slot = split(ia, ib, cost, allowed, shape[0], shape[1])
    if work.size == 0:
        return lone
    from scipy.optimize import linear_sum_assignment

    blocks = [(slice(None), slice(None))]
    if group is not None:
        row_group = group[slot.max(axis=1)]  # every row holds at least one allowed pair
        if row_group.min() != row_group.max():
            blocks = []
            for g in np.unique(row_group).tolist():
                rows = np.flatnonzero(row_group == g)
                blocks.append((rows[:, None], np.flatnonzero((slot[rows] >= 0).any(axis=0))))
    problems = [work[r, c] for r, c in blocks]
    if sum(p.shape[0] >= PARALLEL_MIN_ROWS for p in problems) >= 2:
        solutions = list(_thread_pool().map(linear_sum_assignment, problems))
    else:
        solutions = [linear_sum_assignment(p) for p in problems]
    chosen = [lone]
    for (rows, cols), (r, c) in zip(blocks, solutions, strict=True):
        picked = slot[rows, cols][r, c]
        chosen.append(picked[picked >= 0])
    return np.concatenate(chosen)


#: Rows of an independent assignment problem (one class's ambiguous pairs of a frame) from
#: which solving two of them on threads beats solving them in turn: scipy's solver releases
#: the GIL, but a thread hand-off costs about as much as a 50 x 50 solve (measured on the
#: 2-core build machine: 4 problems of 20 x 20 take 0.06 ms in turn and 1.4 ms on 2 threads,
#: of 200 x 200 4.6 and 3.0 ms).
PARALLEL_MIN_ROWS = 128


@cache
def _thread_pool():
    from concurrent.futures import ThreadPoolExecutor

    return ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 1))


def _split_numpy(ia, ib, cost, allowed, n_det: int, n_trk: int):
    """The lone allowed pairs (ascending pair indices) and the rest as a dense problem: the
    (R, C) cost matrix over the rest's rows and columns (ascending) with the sentinel for
    forbidden pairs, and the (R, C) pair index of each cell (-1: forbidden)."""
    k = np.flatnonzero(allowed)
    a, b = ia[k], ib[k]
    lone = np.bincount(a, minlength=n_det)[a] == 1
    lone &= np.bincount(b, minlength=n_trk)[b] == 1
    if lone.all():
        return k, np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int64)
    rest = k[~lone]
    ri, n_rows = _compact(ia[rest], n_det)
    ci, n_cols = _compact(ib[rest], n_trk)
    sub = cost[rest]
    sentinel = 2.0 * min(n_rows, n_cols) * max(float(np.abs(sub).max()), 1.0) + 1.0
    work = np.full((n_rows, n_cols), sentinel)
    work[ri, ci] = sub
    slot = np.full(work.shape, -1, dtype=np.int64)
    slot[ri, ci] = rest
    return k[lone], work, slot


def _compact(index: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """``index`` (K,) values in ``0 .. n-1`` renumbered ``0 .. m-1`` in increasing order, and m."""
    present = np.zeros(n, dtype=bool)
    present[index] = True
    rank = np.cumsum(present)
    return rank[index] - 1, int(rank[-1])


@njit(boundscheck=False)
def _split_kernel(ia, ib, cost, allowed, n_det, n_trk):
    """numba twin of :func:`_split_numpy` (same outputs, one pass over the pairs)."""
    K = ia.shape[0]
    deg_d = np.zeros(n_det, dtype=np.int64)
    deg_t = np.zeros(n_trk, dtype=np.int64)
    for p in range(K):
        if allowed[p]:
            deg_d[ia[p]] += 1
            deg_t[ib[p]] += 1
    lone = np.empty(K, dtype=np.int64)
    in_rest = np.zeros(K, dtype=np.bool_)
    row = np.full(n_det, -1, dtype=np.int64)
    col = np.full(n_trk, -1, dtype=np.int64)
    n_lone = 0
    n_rest = 0
    scale = 0.0
    for p in range(K):
        if not allowed[p]:
            continue
        if deg_d[ia[p]] == 1 and deg_t[ib[p]] == 1:
            lone[n_lone] = p
            n_lone += 1
        else:
            in_rest[p] = True
            n_rest += 1
            row[ia[p]] = 0
            col[ib[p]] = 0
            scale = max(scale, abs(cost[p]))
    if n_rest == 0:
        return lone[:n_lone], np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int64)
    n_rows = 0
    for i in range(n_det):
        if row[i] == 0:
            row[i] = n_rows
            n_rows += 1
    n_cols = 0
    for j in range(n_trk):
        if col[j] == 0:
            col[j] = n_cols
            n_cols += 1
    sentinel = 2.0 * min(n_rows, n_cols) * max(scale, 1.0) + 1.0
    work = np.full((n_rows, n_cols), sentinel)
    slot = np.full((n_rows, n_cols), -1, dtype=np.int64)
    for p in range(K):
        if in_rest[p]:
            work[row[ia[p]], col[ib[p]]] = cost[p]
            slot[row[ia[p]], col[ib[p]]] = p
    return lone[:n_lone], work, slot
