"""Ground truth and tracking results as flat arrays, prepared the way the nuScenes devkit (1.2.0)
prepares them for its tracking evaluation.

Steps (see :func:`prepare`): read the split's samples, the tracking-class annotations and the
submission; drop boxes beyond the class range from the ego pose, ground truth without lidar or
radar points and bicycles / motorcycles inside bike racks; replace each result box's score by the
mean score of its track (per scene); fill the gaps inside every track by linear interpolation with
the devkit's weight (the weight of the *right* box is ``(t_right - t) / (t_right - t_left)``, the
inverse of a proper interpolation). Boxes keep the devkit's order within a sample (file order, then
interpolated boxes in order of their track's first appearance), which decides ties in matching.

Readers: :mod:`.fast_load`; the arrays: :mod:`.fast_boxes`.
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.eval.nuscenes.fast_boxes import CLASS_INDEX, BoxTable, Frames, Prepared, RawBoxes
from easypoly.eval.nuscenes.fast_load import load_frames, load_ground_truth, load_results

#: Classes removed inside bike racks.
RACK_FILTERED_CLASSES = ("bicycle", "motorcycle")
#: Evaluation range (m, from the ego pose in the xy plane) of each class.
CLASS_RANGE: dict[str, float] = {
    "bicycle": 40,
    "bus": 50,
    "car": 50,
    "motorcycle": 40,
    "pedestrian": 40,
    "trailer": 50,
    "truck": 50,
}


def _rotation_matrices(q: np.ndarray) -> np.ndarray:
    """(K, 4) quaternions ``w, x, y, z`` (normalised here) -> (K, 3, 3) rotation matrices."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def in_bike_racks(points: np.ndarray, frame: np.ndarray, racks: list) -> np.ndarray:
    """(N,) bool: whether each (N, 3) point lies in a bike rack of its frame (closed box test:
    projections on the box edges from one corner within the edge lengths, as the devkit tests)."""
    inside = np.zeros(len(points), dtype=bool)
    if not racks or not len(points):
        return inside
    rack_frame = np.array([r[0] for r in racks], dtype=np.int64)
    centre = np.array([r[1] for r in racks], dtype=np.float64).reshape(-1, 3)
    wlh = np.array([r[2] for r in racks], dtype=np.float64).reshape(-1, 3)
    rot = _rotation_matrices(np.array([r[3] for r in racks], dtype=np.float64).reshape(-1, 4))
    half = np.stack([wlh[:, 1], wlh[:, 0], wlh[:, 2]], axis=1) / 2  # along the box x, y, z axes
    corner = centre + np.einsum("kij,kj->ki", rot, half)
    edges = -2 * half[:, :, None] * np.transpose(rot, (0, 2, 1))  # (K, 3 axes, 3 coords)
    for k in range(len(racks)):
        sel = np.flatnonzero(frame == rack_frame[k])
        if not len(sel):
            continue
        v = points[sel] - corner[k]
        proj = v @ edges[k].T
        lim = np.einsum("ij,ij->i", edges[k], edges[k])
        inside[sel] |= ((proj >= 0) & (proj <= lim)).all(axis=1)
    return inside


def filter_boxes(raw: RawBoxes, frames: Frames, racks: list) -> np.ndarray:
    """Boolean mask of the boxes the devkit keeps: within the class range of the ego position,
    not known to hold zero points, and (bicycles, motorcycles) not inside a bike rack."""
    d = raw.xyz[:, :2] - frames.ego_xy[raw.frame]
    dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    limit = np.array([CLASS_RANGE[c] for c in NUSCENES_TRACKING_CLASSES], dtype=np.float64)
    keep = (dist < limit[raw.label]) & (raw.num_pts != 0)
    bikes = np.isin(raw.label, [CLASS_INDEX[c] for c in RACK_FILTERED_CLASSES]) & keep
    if racks and bikes.any():
        idx = np.flatnonzero(bikes)
        keep[idx[in_bike_racks(raw.xyz[idx], raw.frame[idx], racks)]] = False
    return keep


def track_mean_scores(track: np.ndarray, score: np.ndarray) -> np.ndarray:
    """(N,) the mean score of each box's track, bit for bit ``np.mean`` over the track's scores in
    box order (rows of equal length are summed together; numpy sums each row pairwise)."""
    if not len(track):
        return score.copy()
    order = np.argsort(track, kind="stable")
    t = track[order]
    starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
    lengths = np.diff(np.r_[starts, len(t)])
    means = np.empty(len(starts))
    s_sorted = score[order]
    for length in np.unique(lengths):
        groups = np.flatnonzero(lengths == length)
        rows = starts[groups][:, None] + np.arange(length)[None, :]
        means[groups] = s_sorted[rows].sum(axis=1) / length
    out = np.empty_like(score)
    out[order] = np.repeat(means, lengths)
    return out


def interpolate(boxes: BoxTable, frames: Frames) -> BoxTable:
    """Fill the frames missing inside each track, as the devkit does, and order every frame as
    the devkit does: the original boxes, then the interpolated ones in order of their track's
    first appearance.

    A box interpolated at time ``t`` between the track's boxes at ``t_l < t < t_r`` gets
    ``(1 - r) * left + r * right`` with ``r = (t_r - t) / (t_r - t_l)`` (sic), the class and id of
    the right box.
    """
    n = len(boxes)
    if n < 2:
        return boxes
    order = np.lexsort((boxes.frame, boxes.track))
    tr, fr = boxes.track[order], boxes.frame[order]
    gap = np.flatnonzero((tr[1:] == tr[:-1]) & (fr[1:] - fr[:-1] > 1))
    if not len(gap):
        return boxes
    left, right = order[gap], order[gap + 1]
    missing = boxes.frame[right] - boxes.frame[left] - 1
    left_r = np.repeat(left, missing)
    right_r = np.repeat(right, missing)
    step = np.arange(len(left_r)) - np.repeat(np.cumsum(missing) - missing, missing) + 1
    new_frame = boxes.frame[left_r] + step
    ts = frames.timestamp
    t_right = ts[boxes.frame[right_r]]
    r = (t_right - ts[new_frame]).astype(np.float64) / (t_right - ts[boxes.frame[left_r]]).astype(
        np.float64
    )
    keep = 1.0 - r
    new_xy = keep[:, None] * boxes.xy[left_r] + r[:, None] * boxes.xy[right_r]
    new_score = keep * boxes.score[left_r] + r * boxes.score[right_r]
    # First appearance of each track = its first box in (frame, file) order.
    first = np.full(int(boxes.track.max()) + 1, n, dtype=np.int64)
    np.minimum.at(first, boxes.track, np.arange(n))
    rank = np.r_[np.arange(n), first[boxes.track[right_r]]]
    frame_all = np.r_[boxes.frame, new_frame]
    is_new = np.r_[np.zeros(n, dtype=np.int8), np.ones(len(new_frame), dtype=np.int8)]
    final = np.lexsort((rank, is_new, frame_all))
    return BoxTable(
        frame=frame_all[final],
        xy=np.ascontiguousarray(np.concatenate([boxes.xy, new_xy])[final]),
        label=np.r_[boxes.label, boxes.label[right_r]][final],
        track=np.r_[boxes.track, boxes.track[right_r]][final],
        score=np.r_[boxes.score, new_score][final],
    )


def prepare(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    results_path: str | os.PathLike[str],
) -> Prepared:
    """Read, filter, score-average and interpolate ground truth and results of ``split``."""
    from easypoly.datasets.nuscenes.tables import PREDEFINED_SPLITS

    frames = load_frames(dataroot, version, split)
    gt_raw, racks = load_ground_truth(dataroot, version, frames)
    pred_raw, meta = load_results(results_path, frames, split in PREDEFINED_SPLITS)
    gt_keep = filter_boxes(gt_raw, frames, racks)
    pred_keep = filter_boxes(pred_raw, frames, racks)
    gt = gt_raw.table(gt_keep)
    pred = pred_raw.table(pred_keep)
    pred = replace(pred, score=track_mean_scores(pred.track, pred.score))
    return Prepared(
        frames=frames,
        gt=interpolate(gt, frames),
        pred=interpolate(pred, frames),
        meta=meta,
    )
