"""Frame-by-frame matching of one class at many score thresholds at once, with the semantics of
``motmetrics.MOTAccumulator.update`` (1.4.0) as the nuScenes devkit drives it, and the
per-threshold CLEAR-MOT counts the devkit reads from it.

Per frame (a sample holding a ground-truth or an above-threshold result box of the class):

1. distances are the xy centre distances computed exactly as ``sklearn``'s
   ``euclidean_distances`` computes them (``|x|^2 - 2 x.y + |y|^2``; the devkit's numbers carry its
   rounding, which is visible for boxes that coincide); pairs at 2 m or more cannot match;
2. continuity: in ground-truth order, an object keeps the result it was last matched to (in any
   earlier frame) if that result is present, not yet taken, and within the gate;
3. the other objects and results are assigned by minimum total distance among the assignments
   with the most pairs (``scipy.optimize.linear_sum_assignment`` on motmetrics' cost matrix,
   called only when the assignment is not forced);
4. a match is an identity switch when the object was last matched to another result.

Thresholds are processed together: the results above a threshold form a nested family, so each
frame is solved once per distinct (result subset, previous matches) combination.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly import _numba
from easypoly.eval.nuscenes import fast_kernel as kern
from easypoly.eval.nuscenes.fast_boxes import BoxTable
from easypoly.eval.nuscenes.fast_kernel import GATE, MATCH, MISS, SWITCH

__all__ = [
    "GATE",
    "MATCH",
    "MISS",
    "SWITCH",
    "Accumulation",
    "accumulate",
    "clear_counts",
    "devkit_distances",
    "min_cost_assignment",
    "solve_frame",
]

#: Distances held at once by the compiled path (entries, 8 bytes each).
_DISTANCE_BUDGET = 1 << 22


def devkit_distances(gt_xy: np.ndarray, pred_xy: np.ndarray) -> np.ndarray:
    """(K, 2), (N, 2) -> (K, N) centre distances with sklearn's float64 arithmetic, bit for bit
    (the matrix product goes through the same BLAS call, so shapes and layout must match the
    devkit's: C-contiguous rows of x, y)."""
    d = -2 * (gt_xy @ pred_xy.T)
    d += np.einsum("ij,ij->i", gt_xy, gt_xy)[:, None]
    d += np.einsum("ij,ij->i", pred_xy, pred_xy)[None, :]
    np.maximum(d, 0, out=d)
    return np.sqrt(d, out=d)


def min_cost_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of motmetrics' scipy assignment of a (K, N) cost matrix with NaN for
    forbidden pairs: forbidden pairs get a cost larger than any assignment of allowed pairs can
    reach, and are dropped from the result."""
    from scipy.optimize import linear_sum_assignment

    valid = np.isfinite(cost)
    if not valid.any():
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if valid.all():
        finite = cost.copy()
    else:
        bound = np.abs(cost[valid]).max() + 1
        finite = np.where(valid, cost, 2 * min(cost.shape) * bound + 1)
    rows, cols = linear_sum_assignment(finite)
    keep = valid[rows, cols]
    return rows[keep], cols[keep]


def _is_forced(valid: np.ndarray) -> bool:
    """True when no object and no result has two admissible partners (the assignment is then
    every admissible pair)."""
    return bool(valid.sum(axis=0).max() <= 1 and valid.sum(axis=1).max() <= 1)


def solve_frame(
    prev: np.ndarray, hyp: np.ndarray, dist: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One frame of ``MOTAccumulator.update``.

    ``prev`` (K,) the result each object was last matched to (-1: never), ``hyp`` (N,) result
    ids, ``dist`` (K, N), ``valid`` (K, N) pairs within the gate. Returns ``col`` (K,) the matched
    result column (-1: miss) and ``switch`` (K,) bool.
    """
    k, n = dist.shape
    col = np.full(k, -1, dtype=np.int64)
    switch = np.zeros(k, dtype=bool)
    taken = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(prev >= 0):
        js = np.flatnonzero(~taken & (hyp == prev[i]))
        if len(js) and valid[i, js[0]]:
            col[i] = js[0]
            taken[js[0]] = True
    free = valid.copy()
    free[col >= 0, :] = False
    free[:, taken] = False
    if not free.any():
        return col, switch
    if _is_forced(free):
        rows, cols = np.nonzero(free)
    else:
        cost = np.where(free, dist, np.nan)
        rows, cols = min_cost_assignment(cost)
    col[rows] = cols
    switch[rows] = (prev[rows] >= 0) & (prev[rows] != hyp[cols])
    return col, switch


@dataclass(frozen=True, eq=False)
class Accumulation:
    """Per-threshold outcome of every ground-truth box of one class (T thresholds, G boxes).

    ``status`` (T, G) int8 MISS / MATCH / SWITCH; ``dist`` (T, G) matched distance (m, 0 for
    misses); ``frame_id`` (T, G) the devkit's frame counter of the box's frame (frames holding no
    box of the class at that threshold are not counted); ``num_frames`` (T,); ``false_positives``
    (T,); ``match_scores`` the scores of the results in MATCH events (filled when requested);
    ``result_status`` (T, P) int8 the outcome of every result box (MATCH / SWITCH where it matched
    a ground-truth box, MISS otherwise: a false positive when its score reaches the threshold)
    when requested with ``keep_result_status``, else None.
    """

    status: np.ndarray
    dist: np.ndarray
    frame_id: np.ndarray
    num_frames: np.ndarray
    false_positives: np.ndarray
    match_scores: np.ndarray
    result_status: np.ndarray | None = None


def accumulate(
    gt: BoxTable,
    pred: BoxTable,
    thresholds: np.ndarray,
    collect_scores: bool = False,
    keep_result_status: bool = False,
) -> Accumulation:
    """Match one class's ground truth ``gt`` and results ``pred`` (both in frame order) at each
    of the ascending score ``thresholds`` (T,) (results with ``score >= threshold`` take part);
    ``collect_scores`` (one threshold only) keeps the scores of the MATCH events;
    ``keep_result_status`` keeps the (T, P) outcome of every result box (``result_status``),
    which the matching computes anyway (the per-box error views read it)."""
    thresholds = np.asarray(thresholds, dtype=np.float64)
    if np.any(np.diff(thresholds) < 0):
        raise ValueError("thresholds must be ascending")
    if collect_scores and len(thresholds) != 1:
        raise ValueError("match scores are collected for a single threshold")
    n_t, n_gt = len(thresholds), len(gt)
    frames = np.union1d(gt.frame, pred.frame)
    g_lo = np.searchsorted(gt.frame, frames, "left")
    g_hi = np.searchsorted(gt.frame, frames, "right")
    p_lo = np.searchsorted(pred.frame, frames, "left")
    p_hi = np.searchsorted(pred.frame, frames, "right")
    active = pred.score[None, :] >= thresholds[:, None]
    csum = np.zeros((n_t, len(pred) + 1), dtype=np.int64)
    np.cumsum(active, axis=1, out=csum[:, 1:])
    counts = csum[:, p_hi] - csum[:, p_lo]  # (T, frames) active results per frame
    has_gt = g_hi > g_lo
    processed = has_gt[None, :] | (counts > 0)
    false_pos = counts[:, ~has_gt].sum(axis=1)

    status = np.zeros((n_t, n_gt), dtype=np.int8)
    dist = np.zeros((n_t, n_gt))
    n_obj = int(gt.track.max()) + 1 if n_gt else 0
    last = np.full((n_t, n_obj), -1, dtype=np.int64)  # result each object was last matched to
    both = np.flatnonzero(has_gt & (p_hi > p_lo))
    frame_range = (g_lo[both], g_hi[both], p_lo[both], p_hi[both])
    run = _run_compiled if _numba.enabled() else _run_numpy
    pred_match = run(
        gt, pred, thresholds, counts[:, both], frame_range, last, status, dist, false_pos
    )
    scores = pred.score[pred_match[0] == MATCH] if collect_scores else np.zeros(0)
    frame_counter = np.cumsum(processed, axis=1) - 1
    box_frame = np.searchsorted(frames, gt.frame)
    return Accumulation(
        status=status,
        dist=dist,
        frame_id=frame_counter[:, box_frame],
        num_frames=processed.sum(axis=1),
        false_positives=false_pos,
        match_scores=scores,
        result_status=pred_match if keep_result_status else None,
    )


def clear_counts(acc: Accumulation, gt_track: np.ndarray) -> dict[str, np.ndarray]:
    """Per-threshold (T,) counts of the devkit's motmetrics summary from an accumulation of the
    G boxes with track ids ``gt_track`` (G,).

    Keys: ``num_frames``, ``num_objects``, ``num_matches``, ``num_switches``,
    ``num_false_positives``, ``num_misses``, ``dist_sum``, ``mostly_tracked``, ``mostly_lost``,
    ``frag`` (runs of misses between a track's first and last detection), ``tid_sum``,
    ``lgd_sum`` (frames, summed over detected objects), ``detected_objects``.
    """
    n_t, n_gt = acc.status.shape
    status = acc.status
    det = status > 0
    out = {
        "num_frames": acc.num_frames,
        "num_objects": np.full(n_t, n_gt, dtype=np.int64),
        "num_matches": (status == MATCH).sum(axis=1),
        "num_switches": (status == SWITCH).sum(axis=1),
        "num_false_positives": acc.false_positives,
        "num_misses": (status == MISS).sum(axis=1),
        "dist_sum": np.where(det, acc.dist, 0.0).sum(axis=1),
    }
    order = np.argsort(gt_track, kind="stable")  # by object, then frame
    track = gt_track[order]
    starts = np.flatnonzero(np.r_[True, track[1:] != track[:-1]])
    ends = np.r_[starts[1:], n_gt] - 1
    lengths = ends - starts + 1
    det = det[:, order]
    fid = acc.frame_id[:, order]
    pos = np.arange(n_gt)

    n_det = np.add.reduceat(det, starts, axis=1)
    ratio = n_det / lengths
    out["mostly_tracked"] = (ratio >= 0.8).sum(axis=1)
    out["mostly_lost"] = (ratio < 0.2).sum(axis=1)
    detected_obj = n_det > 0
    out["detected_objects"] = detected_obj.sum(axis=1)

    first_det = np.minimum.reduceat(np.where(det, pos, n_gt), starts, axis=1)
    last_det = np.maximum.reduceat(np.where(det, pos, -1), starts, axis=1)
    last_det_box = np.repeat(last_det, lengths, axis=1)
    same = track[1:] == track[:-1]
    out["frag"] = (same & det[:, :-1] & ~det[:, 1:] & (pos[1:] < last_det_box[:, 1:])).sum(axis=1)

    rows = np.arange(n_t)[:, None]
    first_det_c = np.minimum(first_det, n_gt - 1)
    last_det_c = np.maximum(last_det, 0)
    lead = fid[rows, first_det_c] - fid[:, starts]
    trail = fid[:, ends] - fid[rows, last_det_c]
    out["tid_sum"] = np.where(detected_obj, lead, 0).sum(axis=1)
    # Inner gaps: frames between consecutive detections of the same object.
    obj_rank = np.repeat(np.arange(len(starts)), lengths)
    span = int(fid.max()) + 2 if n_gt else 1
    key = obj_rank[None, :] * span + fid
    prev_key = np.maximum.accumulate(np.where(det, key, -1), axis=1)
    prev_key = np.concatenate([np.full((n_t, 1), -1), prev_key[:, :-1]], axis=1)
    same_obj_prev = prev_key >= obj_rank[None, :] * span
    inner = np.where(det & same_obj_prev, key - prev_key - 1, 0)
    inner_max = np.maximum.reduceat(inner, starts, axis=1)
    gap = np.maximum(np.maximum(lead, trail), inner_max)
    out["lgd_sum"] = np.where(detected_obj, gap, 0).sum(axis=1)
    return out


def _run_numpy(gt, pred, thresholds, counts, frame_range, last, status, dist, false_pos):
    """Frame loop of :func:`accumulate` in numpy (thresholds with the same result subset and the
    same previous matches solved once); fills the outputs, returns (T, P) result status."""
    n_t = len(thresholds)
    pred_status = np.zeros((n_t, len(pred)), dtype=np.int8)
    active = pred.score[None, :] >= thresholds[:, None]
    for u, (ga, gb, pa, pb) in enumerate(zip(*frame_range, strict=True)):
        cnt = counts[:, u]
        n_all = pb - pa
        bounds = np.r_[0, np.flatnonzero(cnt[1:] != cnt[:-1]) + 1, n_t]
        obj = gt.track[ga:gb]
        gt_xy = gt.xy[ga:gb]
        for r0, r1 in zip(bounds[:-1], bounds[1:], strict=True):
            n = cnt[r0]
            if n == 0:
                continue
            if n == n_all:
                cols = np.arange(pa, pb)
                pred_xy = pred.xy[pa:pb]
            else:
                cols = pa + np.flatnonzero(active[r0, pa:pb])
                pred_xy = pred.xy[cols]
            d = devkit_distances(gt_xy, pred_xy)
            valid = d < GATE
            if not valid.any():
                false_pos[r0:r1] += n
                continue
            hyp = pred.track[cols]
            if _is_forced(valid):
                ii, jj = np.nonzero(valid)
                o, h = obj[ii], hyp[jj]
                prev = last[r0:r1, o]
                kind = np.where((prev >= 0) & (prev != h), SWITCH, MATCH)
                status[r0:r1, ga + ii] = kind
                dist[r0:r1, ga + ii] = d[ii, jj]
                last[r0:r1, o] = h
                pred_status[r0:r1, cols[jj]] = kind
                false_pos[r0:r1] += n - len(ii)
                continue
            prev_rows = last[r0:r1][:, obj]
            groups: dict[bytes, list[int]] = {}
            for t in range(r1 - r0):
                groups.setdefault(prev_rows[t].tobytes(), []).append(r0 + t)
            for rows_t in groups.values():
                col, sw = solve_frame(prev_rows[rows_t[0] - r0], hyp, d, valid)
                ii = np.flatnonzero(col >= 0)
                jj = col[ii]
                kind = np.where(sw[ii], SWITCH, MATCH)
                status[np.ix_(rows_t, ga + ii)] = kind
                dist[np.ix_(rows_t, ga + ii)] = d[ii, jj]
                last[np.ix_(rows_t, obj[ii])] = hyp[jj]
                pred_status[np.ix_(rows_t, cols[jj])] = kind
                false_pos[rows_t] += n - len(ii)
    return pred_status


def _run_compiled(gt, pred, thresholds, counts, frame_range, last, status, dist, false_pos):
    """Frame loop of :func:`accumulate` with the numba kernel (same results as the numpy loop)."""
    g_lo, g_hi, p_lo, p_hi = frame_range
    n_t = len(thresholds)
    pred_status = np.zeros((n_t, len(pred)), dtype=np.int8)
    if not len(g_lo):
        return pred_status
    combo_of, u_c, n_cols, col_off, cols = kern.combos(
        counts, g_lo, g_hi, p_lo, p_hi, pred.score, thresholds
    )
    k_max = int((g_hi - g_lo).max())
    n_max = int((p_hi - p_lo).max())
    k_c = (g_hi - g_lo)[u_c]
    # Distance matrices are built for chunks of frames, to bound memory on large splits.
    frame_size = np.bincount(u_c, weights=k_c * n_cols, minlength=len(g_lo))
    chunk = ((np.cumsum(frame_size) - frame_size) // _DISTANCE_BUDGET).astype(np.int64)
    bounds = np.r_[0, np.flatnonzero(chunk[1:] != chunk[:-1]) + 1, len(g_lo)]
    d_off = np.zeros(len(u_c), dtype=np.int64)
    cursor = np.zeros(3, dtype=np.int64)
    taken = np.zeros(n_max, dtype=np.bool_)
    row_col = np.zeros(k_max, dtype=np.int64)
    free = np.zeros(k_max * n_max, dtype=np.bool_)
    lsa = np.zeros(1 + 2 * k_max, dtype=np.int64)
    cache_mask = np.zeros(k_max * n_max, dtype=np.bool_)
    cache = np.full(4 + 2 * k_max, -1, dtype=np.int64)
    for u0, u1 in zip(bounds[:-1], bounds[1:], strict=True):
        c0, c1 = np.searchsorted(u_c, [u0, u1])
        d_off[c0:c1], d_buf = kern.combo_distances(
            gt.xy, pred.xy, k_c[c0:c1], g_lo[u_c[c0:c1]], n_cols[c0:c1], col_off[c0:c1], cols
        )
        lo, hi = g_lo[u0:u1], g_hi[u0:u1]
        combo_chunk = np.ascontiguousarray(combo_of[:, u0:u1])
        cursor[:] = 0
        cache[:] = -1
        args = (lo, hi, combo_chunk, n_cols, col_off, cols, d_off, d_buf, gt.track, pred.track,
                last, status, dist, false_pos, pred_status, cursor, taken, row_col, free, lsa,
                cache_mask, cache)  # fmt: skip
        while kern.match_kernel(*args):
            ui, t = int(cursor[0]), int(cursor[1])
            c = int(combo_chunk[t, ui])
            k, n = int(hi[ui] - lo[ui]), int(n_cols[c])
            mask = free[: k * n].reshape(k, n)
            d = d_buf[d_off[c] : d_off[c] + k * n].reshape(k, n)
            rows, cols_sel = min_cost_assignment(np.where(mask, d, np.nan))
            lsa[0] = len(rows)
            lsa[1 : 1 + len(rows)] = rows
            lsa[1 + len(rows) : 1 + 2 * len(rows)] = cols_sel
    return pred_status
