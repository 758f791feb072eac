"""Compiled (numba) path of :func:`easypoly.eval.nuscenes.fast_match.accumulate`.

Same semantics as the numpy path, organised for speed:

1. every (frame, result subset) combination that some threshold needs is listed up front, and
   its distance matrix computed exactly as sklearn does, batched by matrix shape (a batched
   matrix product makes the same BLAS call per matrix, so the numbers are the same);
2. a kernel walks the frames and thresholds, applying continuity and forced assignments itself;
   when an assignment is not forced it returns, the caller solves it with
   :func:`~easypoly.eval.nuscenes.fast_match.min_cost_assignment` (scipy), and the kernel resumes
   (the last solution is reused while the next threshold poses the same problem).
"""

from __future__ import annotations

import numpy as np

from easypoly._numba import njit

#: Centre distance (m) at and beyond which a pair cannot match (the devkit's ``dist_th_tp``).
GATE = 2.0

#: Status codes of a ground-truth box (and of a matched result) at one threshold.
MISS, MATCH, SWITCH = 0, 1, 2


def combos(
    cnt: np.ndarray, g_lo: np.ndarray, g_hi: np.ndarray, p_lo: np.ndarray, p_hi: np.ndarray,
    score: np.ndarray, thresholds: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The (frame, result subset) combinations of U frames at T ascending thresholds.

    ``cnt`` (T, U) active results per frame (non-increasing in T). Returns ``combo_of`` (T, U)
    combination index (-1: no active result), the frame ``u_c`` (C,), ``n_cols`` (C,),
    ``col_off`` (C,) and ``cols`` (sum n_cols,) the absolute indices of each combination's active
    results in frame order.
    """
    n_t, n_u = cnt.shape
    start = np.ones((n_t, n_u), dtype=bool)
    start[1:] = cnt[1:] != cnt[:-1]
    start &= cnt > 0
    u_c, t_c = np.nonzero(start.T)  # combinations ordered by frame, then threshold
    ids = np.full((n_u, n_t), -1, dtype=np.int64)
    ids[u_c, t_c] = np.arange(len(u_c))
    combo_of = np.maximum.accumulate(ids, axis=1).T.copy()
    combo_of[cnt == 0] = -1
    n_cols = cnt[t_c, u_c].astype(np.int64)
    length = (p_hi - p_lo)[u_c]
    owner = np.repeat(np.arange(len(u_c)), length)
    cand = p_lo[u_c][owner] + np.arange(len(owner)) - np.repeat(np.cumsum(length) - length, length)
    cols = cand[score[cand] >= thresholds[t_c][owner]]
    col_off = np.cumsum(n_cols) - n_cols
    return combo_of, u_c, n_cols, col_off, cols


def combo_distances(
    gt_xy: np.ndarray, pred_xy: np.ndarray, k: np.ndarray, g_start: np.ndarray,
    n_cols: np.ndarray, col_off: np.ndarray, cols: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Distance matrices (row-major, flat) of C combinations with ``k`` (C,) ground-truth rows
    from ``g_start`` and ``n_cols`` results ``cols[col_off:]``; returns (offsets (C,), buffer)."""
    size = k * n_cols
    d_off = np.cumsum(size) - size
    buf = np.empty(int(size.sum()))
    if not len(k):  # no frame with both ground truth and an active result
        return d_off, buf
    shape_key = k * (int(n_cols.max(initial=0)) + 1) + n_cols
    order = np.argsort(shape_key, kind="stable")
    key_sorted = shape_key[order]
    bounds = np.r_[0, np.flatnonzero(key_sorted[1:] != key_sorted[:-1]) + 1, len(order)]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        group = order[a:b]
        kk, nn = int(k[group[0]]), int(n_cols[group[0]])
        x = gt_xy[g_start[group][:, None] + np.arange(kk)]
        y = pred_xy[cols[col_off[group][:, None] + np.arange(nn)]]
        d = -2 * (x @ y.transpose(0, 2, 1))
        d += np.einsum("bij,bij->bi", x, x)[:, :, None]
        d += np.einsum("bij,bij->bi", y, y)[:, None, :]
        np.maximum(d, 0, out=d)
        np.sqrt(d, out=d)
        buf[d_off[group][:, None] + np.arange(kk * nn)] = d.reshape(len(group), kk * nn)
    return d_off, buf


@njit
def _record(t, i, g, col, obj, hyp, dist_ij, status, dist, last, pred_status):
    """Record the match of ground-truth row ``g + i`` with result ``col`` at threshold ``t``: a
    SWITCH when the object's last matched hypothesis was another one, else a MATCH."""
    prev = last[t, obj[g + i]]
    kind = SWITCH if (prev >= 0 and prev != hyp[col]) else MATCH
    status[t, g + i] = kind
    dist[t, g + i] = dist_ij
    last[t, obj[g + i]] = hyp[col]
    pred_status[t, col] = kind


@njit
def _record_pairs(pairs, start, t, g, co, off, n, cols, obj, hyp, d_buf, status, dist, last,
                  pred_status):  # fmt: skip
    """:func:`_record` the ``m = pairs[start - 1]`` (row, column) pairs stored as rows
    ``pairs[start:start + m]`` then columns ``pairs[start + m:start + 2 m]``; returns m."""
    m = pairs[start - 1]
    for q in range(m):
        i = pairs[start + q]
        j = pairs[start + m + q]
        _record(t, i, g, cols[co + j], obj, hyp, d_buf[off + i * n + j],
                status, dist, last, pred_status)  # fmt: skip
    return m


@njit
def match_kernel(
    g_lo, g_hi, combo_of, n_cols, col_off, cols, d_off, d_buf, obj, hyp,
    last, status, dist, fp, pred_status, cursor, taken, row_col, free, lsa, cache_mask, cache,
):  # fmt: skip
    """Walk frames ``cursor[0]:`` and thresholds; return 1 when the assignment of the problem at
    (``cursor[0]``, ``cursor[1]``) is needed (its admissible pairs in ``free``), 0 when done.

    Called again with ``cursor[2] == 1`` after ``lsa`` (``[n, rows..., cols...]``) was filled, it
    applies the solution and goes on. ``cache`` (``[frame, combination, size, n, rows...,
    cols...]``) and ``cache_mask`` keep the last solution. Outputs (``last``, ``status``,
    ``dist``, ``fp``, ``pred_status``) are updated in place.
    """
    n_t = combo_of.shape[0]
    n_u = combo_of.shape[1]
    ui = cursor[0]
    t = cursor[1]
    resume = cursor[2] == 1
    while ui < n_u:
        g = g_lo[ui]
        k = g_hi[ui] - g
        while t < n_t:
            c = combo_of[t, ui]
            if c < 0:
                t += 1
                continue
            n = n_cols[c]
            off = d_off[c]
            co = col_off[c]
            matched = 0
            if resume:
                resume = False
                for i in range(k):
                    if row_col[i] >= 0:
                        matched += 1
                m = _record_pairs(lsa, 1, t, g, co, off, n, cols, obj, hyp, d_buf,
                                  status, dist, last, pred_status)  # fmt: skip
                matched += m
                cache[0] = ui
                cache[1] = c
                cache[2] = k * n
                cache[3] = m
                for q in range(k * n):
                    cache_mask[q] = free[q]
                for q in range(2 * m):
                    cache[4 + q] = lsa[1 + q]
                fp[t] += n - matched
                t += 1
                continue
            for j in range(n):
                taken[j] = False
            for i in range(k):
                row_col[i] = -1
            # 1. continuity with the last matched result
            for i in range(k):
                hp = last[t, obj[g + i]]
                if hp < 0:
                    continue
                for j in range(n):
                    if not taken[j] and hyp[cols[co + j]] == hp:
                        if d_buf[off + i * n + j] < GATE:
                            row_col[i] = j
                            taken[j] = True
                            _record(t, i, g, cols[co + j], obj, hyp, d_buf[off + i * n + j],
                                    status, dist, last, pred_status)  # fmt: skip
                            matched += 1
                        break
            # 2. the remaining admissible pairs
            any_free = False
            forced = True
            for i in range(k):
                deg = 0
                for j in range(n):
                    ok = row_col[i] < 0 and not taken[j] and d_buf[off + i * n + j] < GATE
                    free[i * n + j] = ok
                    if ok:
                        deg += 1
                        any_free = True
                if deg > 1:
                    forced = False
            if any_free and forced:
                for j in range(n):
                    deg = 0
                    for i in range(k):
                        if free[i * n + j]:
                            deg += 1
                    if deg > 1:
                        forced = False
                        break
            if any_free and forced:
                for i in range(k):
                    for j in range(n):
                        if free[i * n + j]:
                            _record(t, i, g, cols[co + j], obj, hyp, d_buf[off + i * n + j],
                                    status, dist, last, pred_status)  # fmt: skip
                            matched += 1
            elif any_free:
                same = cache[0] == ui and cache[1] == c and cache[2] == k * n
                if same:
                    for q in range(k * n):
                        if cache_mask[q] != free[q]:
                            same = False
                            break
                if not same:
                    cursor[0] = ui
                    cursor[1] = t
                    cursor[2] = 1
                    return 1
                matched += _record_pairs(cache, 4, t, g, co, off, n, cols, obj, hyp, d_buf,
                                         status, dist, last, pred_status)  # fmt: skip
            fp[t] += n - matched
            t += 1
        t = 0
        ui += 1
    cursor[0] = n_u
    cursor[1] = 0
    cursor[2] = 0
    return 0
