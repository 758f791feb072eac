"""The sparse, piecewise optimal assignment (every optimal matcher's solver) equals scipy's
solve of the whole dense matrix."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba_switch import numba_enabled

from easypoly.association import solve
from easypoly.association.solve import assign_pairs


def dense_solve(dense: np.ndarray, allowed: np.ndarray) -> list[tuple[int, int]]:
    """Oracle: scipy on the whole (D, T) matrix, forbidden cells at a sentinel above any
    difference in allowed total cost; the allowed pairs of its solution, sorted."""
    from scipy.optimize import linear_sum_assignment

    if not allowed.any():
        return []
    scale = max(float(np.abs(dense[allowed]).max()), 1.0)
    work = np.where(allowed, dense, 2.0 * min(dense.shape) * scale + 1.0)
    r, c = linear_sum_assignment(work)
    keep = allowed[r, c]
    return sorted(zip(r[keep].tolist(), c[keep].tolist(), strict=True))


def _pairs_of(seed: int):
    """A random sparse problem: a few blocks of candidate pairs, lone pairs among them."""
    rng = np.random.default_rng(seed)
    d, t = int(rng.integers(1, 15)), int(rng.integers(1, 15))
    mask = rng.random((d, t)) < rng.uniform(0.05, 0.5)
    ia, ib = np.nonzero(mask)
    cost = rng.uniform(0.0, 2.0, ia.size)
    return ia.astype(np.int64), ib.astype(np.int64), cost, (d, t)


@pytest.mark.parametrize("numba_on", [False, True])
@settings(max_examples=150, deadline=None)
@given(st.integers(0, 100_000), st.floats(0.0, 2.0))
def test_assign_pairs_equals_hungarian_and_dto(numba_on, seed, tau):
    """Both splits (numba kernel, numpy) give the dense solve's matches, with the threshold
    in the solver (Hungarian) or after it (DTO)."""
    with numba_enabled(numba_on):
        _check(seed, tau)


def _check(seed, tau):
    ia, ib, cost, shape = _pairs_of(seed)
    dense = np.full(shape, np.inf)
    dense[ia, ib] = cost

    finite = np.isfinite(dense)
    k = assign_pairs(ia, ib, cost, cost <= tau, shape)
    got = sorted(zip(ia[k].tolist(), ib[k].tolist(), strict=True))
    assert got == dense_solve(dense, finite & (dense <= tau))

    k = assign_pairs(ia, ib, cost, np.ones(ia.size, bool), shape)
    k = k[cost[k] <= tau]
    got = sorted(zip(ia[k].tolist(), ib[k].tolist(), strict=True))
    assert got == [(i, j) for i, j in dense_solve(dense, finite) if dense[i, j] <= tau]


@pytest.mark.parametrize("parallel", [False, True])
@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000), st.floats(0.0, 2.0))
def test_assign_pairs_by_class_equals_the_joint_solve(parallel, seed, tau):
    """Per-class problems (solved in turn, or on threads) give the dense solver's matches on
    the whole block-diagonal problem."""
    rng = np.random.default_rng(seed)
    parts, off_d, off_t = [], 0, 0
    for g in range(int(rng.integers(1, 4))):  # classes: disjoint rows and columns
        ia, ib, cost, (d, t) = _pairs_of(seed + g)
        parts.append((ia + off_d, ib + off_t, cost, np.full(ia.size, g)))
        off_d, off_t = off_d + d, off_t + t
    ia, ib, cost, group = (np.concatenate(x) for x in zip(*parts, strict=True))
    dense = np.full((off_d, off_t), np.inf)
    dense[ia, ib] = cost
    saved = solve.PARALLEL_MIN_ROWS
    solve.PARALLEL_MIN_ROWS = 1 if parallel else saved
    try:
        k = assign_pairs(ia, ib, cost, cost <= tau, (off_d, off_t), group)
    finally:
        solve.PARALLEL_MIN_ROWS = saved
    got = sorted(zip(ia[k].tolist(), ib[k].tolist(), strict=True))
    assert got == dense_solve(dense, np.isfinite(dense) & (dense <= tau))
