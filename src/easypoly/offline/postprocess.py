"""Offline post-processing of one tracked scene: pruning, RTS smoothing, gap filling, rescoring.

:func:`postprocess` takes a scene's tracker output (one :class:`TrackBoxes` per frame, ids
local to the scene) with the frame timestamps and returns the same structure. The steps, each
switched by :class:`OfflineParams`, in this order:

1. **prune**: a track with fewer than ``prune_min_length`` matched boxes *and* a mean
   matched-box score below ``prune_min_score`` is removed; with ``trim_tail``, the predicted
   boxes a track was output with after its last matched box go too (online they bridge a
   missed detection, but no detection came back: the object had gone or the track was lost);
   then, with ``recover`` (:mod:`easypoly.offline.recover`), each track is walked back from its
   first box and forward from its last one, taking the unused detections on its way (matched
   boxes: measurements for the smoother);
2. **fill gaps**: a track absent for at most ``max_gap`` frames between two of its boxes gets a
   box in each of them (``matched=False``): linear in time for centre, size and velocity,
   shortest arc for the heading, score ``gap_score_scale`` x the lower of the two around it;
3. **smooth** (:mod:`easypoly.offline.smoothing`): from each track's first matched box to its
   last box, x, y, z and the heading (unwrapped) are smoothed by constant-velocity RTS with
   the matched boxes as measurements: predicted-only boxes and gaps are missing measurements,
   which the smoother interpolates between matched boxes and extrapolates (constant velocity)
   after the last one; velocity becomes the smoothed (vx, vy); filled boxes take the smoothed
   values too. Boxes before the first matched box (the tracker confirms tracks on a match, so
   it outputs none) are left as they are. w, l, h become the track's median over its matched boxes;
4. **rescore**: every box of a track gets its track's score from its matched boxes' scores
   (:data:`RESCORE_MODES`), blended with its own as track^(1 - a) x own^a
   (``rescore_frame_weight`` a; 0: one score per track);
5. **extend heads**: each track gets ``extend_head`` boxes (``matched=False``) in the frames
   before its first one (not before the scene's first frame), extrapolated back from its first
   box at that box's velocity (centre x, y; z, size, heading and score as the first box's):
   the tracker starts a track on its first detection, and a detector that reports an object
   late usually missed it in the frames before, as it misses it in a track's tail, which the
   tracker covers online (``lifecycle.punish_num``).

Without ``recover`` and ``extend_head`` the result never has a box of a track outside its
first..last frame;
ids, labels and the ``matched`` flag of existing boxes are kept. Rows of each frame come out
sorted by id.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from easypoly.boxes import Boxes, wrap_angle
from easypoly.classes import class_names
from easypoly.offline.recover import RecoverParams, recover
from easypoly.offline.smoothing import rts_constant_velocity, unwrap_masked
from easypoly.tracks import TrackBoxes

#: prior standard deviation of the rate at a track's first matched box: m/s for x, y, z,
#: rad/s for the heading (wide: the rate is learnt from the track's own boxes). The prior mean
#: is the tracker's (vx, vy) there, 0 for z and the heading
RATE_PRIOR_STD = {"position": 20.0, "z": 2.0, "yaw": 3.0}


@dataclass(frozen=True)
class TrackStats:
    """Per-track statistics of the matched boxes' scores, each (K,): ``n`` matched boxes,
    ``mean`` and ``max`` score (over all of the track's boxes where it has no matched one);
    ``output``: the mean score of all the boxes the tracker output for the track (matched and
    predicted), which is what the nuScenes and KITTI evaluations rank tracks by."""

    n: np.ndarray
    mean: np.ndarray
    max: np.ndarray
    output: np.ndarray


def _length_aware(stats: TrackStats, length_scale: float) -> np.ndarray:
    return stats.mean * -np.expm1(-stats.n / length_scale)


#: track score from its stats and ``length_scale`` (frames): ``mean`` / ``max`` of the matched
#: boxes' scores, ``length`` = mean x (1 - exp(-n / length_scale)) with n matched boxes
RESCORE_MODES: dict[str, Callable[[TrackStats, float], np.ndarray]] = {
    "output": lambda stats, _: stats.output,
    "mean": lambda stats, _: stats.mean,
    "max": lambda stats, _: stats.max,
    "length": _length_aware,
}


@dataclass(frozen=True)
class SmoothingParams:
    """RTS smoothing noise: per class name (x, y and heading) or one value (z).

    ``accel_noise`` (m s^-1.5) and ``yaw_accel_noise`` (rad s^-1.5): sqrt of the white-
    acceleration spectral densities; ``position_std`` (m), ``yaw_std`` (rad): measurement
    standard deviations of the tracker's matched boxes; ``z_accel_noise``, ``z_std`` likewise
    for z.
    """

    accel_noise: Mapping[str, float]
    position_std: Mapping[str, float]
    yaw_accel_noise: Mapping[str, float]
    yaw_std: Mapping[str, float]
    z_accel_noise: float = 0.1
    z_std: float = 0.2


@dataclass(frozen=True)
class OfflineParams:
    """What :func:`postprocess` does; each step is off at its default.

    ``smoothing``: None = off. ``max_gap``: longest gap filled, in frames (0 = off).
    ``prune_min_length`` (matched boxes; 0 = off) and ``prune_min_score``; ``trim_tail``: drop
    the predicted boxes after each track's last matched box. ``rescore``: a key of
    :data:`RESCORE_MODES` or ``"none"``; ``rescore_length_scale`` in frames;
    ``rescore_frame_weight`` a in [0, 1]: a box scores track^(1 - a) x own^a. ``extend_head``:
    frames added before each track's first box (0 = off). ``recover``: None = off.
    """

    smoothing: SmoothingParams | None = None
    max_gap: int = 0
    gap_score_scale: float = 0.5
    prune_min_length: int = 0
    prune_min_score: float = 0.0
    trim_tail: bool = False
    rescore: str = "none"
    rescore_length_scale: float = 20.0
    rescore_frame_weight: float = 0.0
    extend_head: int = 0
    recover: RecoverParams | None = None

    def __post_init__(self) -> None:
        if self.rescore != "none" and self.rescore not in RESCORE_MODES:
            known = ", ".join(["none", *RESCORE_MODES])
            raise ValueError(f"unknown rescore mode {self.rescore!r} (known: {known})")
        if not 0.0 <= self.rescore_frame_weight <= 1.0:
            raise ValueError(
                f"rescore_frame_weight must lie in [0, 1], got {self.rescore_frame_weight}"
            )


@dataclass(frozen=True)
class _Cells:
    """Every frame of every track's span, tracks in id order then frames in order (C cells).

    ``track`` (C,) track index, ``start`` (K + 1,) first cell of each track, ``frame`` (C,),
    ``row`` (C,) the input row at that cell or -1.
    """

    track: np.ndarray
    start: np.ndarray
    frame: np.ndarray
    row: np.ndarray


def postprocess(
    frames: Sequence[TrackBoxes],
    timestamps: np.ndarray,
    params: OfflineParams,
    detections: Sequence[Boxes] | None = None,
) -> tuple[TrackBoxes, ...]:
    """The scene's tracks after the offline steps (module docstring).

    Args:
        frames: T TrackBoxes, one per frame; (frame, id) pairs must be unique.
        timestamps: (T,) seconds, strictly increasing.
        params: which steps run, and how.
        detections: T Boxes, the tracker's input per frame (needed by ``params.recover``).

    Returns:
        T TrackBoxes with the input's ids (those of pruned tracks gone), rows sorted by id.
    """
    times = np.asarray(timestamps, dtype=np.float64)
    if times.shape != (len(frames),):
        raise ValueError(f"{len(frames)} frames but timestamps of shape {times.shape}")
    if np.any(np.diff(times) <= 0.0):
        raise ValueError("timestamps must be strictly increasing")
    sizes = [len(f) for f in frames]
    boxes = Boxes.concat([f.boxes for f in frames])
    ids = np.concatenate([f.ids for f in frames]) if frames else np.zeros(0, np.int64)
    matched = np.concatenate([f.matched for f in frames]) if frames else np.zeros(0, bool)
    frame = np.repeat(np.arange(len(frames)), sizes)
    uid, track = np.unique(ids, return_inverse=True)
    stats = _stats(boxes.score, matched, track, uid.size)
    keep = np.ones(len(ids), dtype=bool)
    if params.prune_min_length > 0:
        drop = (stats.n < params.prune_min_length) & (stats.mean < params.prune_min_score)
        keep &= ~drop[track]
    if params.trim_tail:
        last = np.full(uid.size, -1)
        np.maximum.at(last, track[matched], frame[matched])
        keep &= frame <= last[track]
    changed = not keep.all()
    if changed:
        boxes, ids, matched, frame = boxes.take(keep), ids[keep], matched[keep], frame[keep]
    if params.recover is not None:
        if detections is None or len(detections) != len(frames):
            raise ValueError("offline recovery needs the scene's detections, one Boxes per frame")
        used = [np.zeros(0, np.int64) if f.detection is None else f.detection for f in frames]
        found = recover(boxes, ids, frame, detections, used, times, params.recover)
        if found.ids.size:
            changed = True
            boxes = Boxes.concat([boxes, found.boxes])
            ids = np.concatenate([ids, found.ids])
            matched = np.concatenate([matched, np.ones(found.ids.size, dtype=bool)])
            frame = np.concatenate([frame, found.frame])
    if changed:  # the tracker's track means (``output``) survive the cuts and additions
        output = stats.output[np.searchsorted(uid, ids)]
        uid, track = np.unique(ids, return_inverse=True)
        stats = _stats(boxes.score, matched, track, uid.size)
        stats = TrackStats(
            stats.n, stats.mean, stats.max, output[np.unique(ids, return_index=True)[1]]
        )
    if not uid.size:
        return tuple(TrackBoxes.empty() for _ in frames)
    cells = _cells(track, frame, uid.size)
    present = cells.row >= 0
    row = np.where(present, cells.row, 0)
    center, size, yaw = boxes.center[row], boxes.size[row], boxes.yaw[row]
    velocity, score = boxes.velocity[row], boxes.score[row]
    label = boxes.label[cells.row[cells.start[:-1]]][cells.track]
    is_matched = matched[row] & present
    emit = present.copy()
    cell_time = times[cells.frame]
    if params.max_gap > 0:
        emit |= _fill_gaps(
            present, params.max_gap, params.gap_score_scale, cell_time,
            center, size, yaw, velocity, score,
        )  # fmt: skip
    if params.smoothing is not None:
        _smooth(cells, is_matched, cell_time, label, center, size, yaw, velocity, params.smoothing)
    if params.rescore != "none":
        track = RESCORE_MODES[params.rescore](stats, params.rescore_length_scale)[cells.track]
        a = params.rescore_frame_weight
        score = track if a == 0.0 else track ** (1.0 - a) * np.maximum(score, 0.0) ** a
    out = np.flatnonzero(emit)
    out_frame = cells.frame[out]
    result = TrackBoxes(
        Boxes(center[out], size[out], wrap_angle(yaw[out]), velocity[out], score[out], label[out]),
        uid[cells.track[out]],
        is_matched[out],
    )
    if params.extend_head > 0:  # a track's first cell is present, so emitted
        first = np.searchsorted(out, cells.start[:-1])
        head, head_frame = _heads(result, out_frame, first, times, params.extend_head)
        result = TrackBoxes(
            Boxes.concat([result.boxes, head.boxes]),
            np.concatenate([result.ids, head.ids]),
            np.concatenate([result.matched, head.matched]),
        )
        out_frame = np.concatenate([out_frame, head_frame])
    order = np.lexsort((result.ids, out_frame))
    out_frame, result = out_frame[order], result.take(order)
    bounds = np.searchsorted(out_frame, np.arange(len(frames) + 1)).tolist()
    return tuple(result.take(slice(a, b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True))


def _heads(
    rows: TrackBoxes, frame: np.ndarray, first_cell: np.ndarray, times: np.ndarray, n: int
) -> tuple[TrackBoxes, np.ndarray]:
    """Up to ``n`` boxes before each track's first box, at constant velocity, and their frames.

    ``rows``: the emitted boxes in cell order (tracks in id order, frames in order), ``frame``
    their frames, ``first_cell`` (K,) the index in ``rows`` of each track's first box."""
    step = np.arange(1, n + 1)
    at = np.repeat(first_cell, n)
    new_frame = frame[at] - np.tile(step, first_cell.size)
    keep = new_frame >= 0
    at, new_frame = at[keep], new_frame[keep]
    boxes = rows.boxes.take(at)
    back = (times[frame[at]] - times[new_frame])[:, None] * boxes.velocity
    center = boxes.center.copy()
    center[:, :2] -= back
    head = TrackBoxes(boxes.replace(center=center), rows.ids[at], np.zeros(at.size, dtype=bool))
    return head, new_frame


def _stats(score: np.ndarray, matched: np.ndarray, track: np.ndarray, k: int) -> TrackStats:
    """Score statistics of K tracks from their rows: ``score``, ``matched``, ``track`` (N,)."""
    n = np.bincount(track[matched], minlength=k)
    use = matched | (n == 0)[track]
    mean = np.bincount(track[use], weights=score[use], minlength=k) / np.maximum(
        np.bincount(track[use], minlength=k), 1
    )
    top = np.full(k, -np.inf)
    np.maximum.at(top, track[use], score[use])
    output = np.bincount(track, weights=score, minlength=k) / np.maximum(
        np.bincount(track, minlength=k), 1
    )
    return TrackStats(n, mean, top, output)


def _cells(track: np.ndarray, frame: np.ndarray, k: int) -> _Cells:
    """The cells of K tracks from their rows' ``track`` and ``frame`` (N,)."""
    first = np.full(k, np.iinfo(np.int64).max)
    last = np.full(k, -1)
    np.minimum.at(first, track, frame)
    np.maximum.at(last, track, frame)
    start = np.concatenate([[0], np.cumsum(last - first + 1)])
    cell_track = np.repeat(np.arange(k), last - first + 1)
    cell_frame = first[cell_track] + np.arange(start[-1]) - start[cell_track]
    at = start[track] + frame - first[track]
    if np.unique(at).size != at.size:
        raise ValueError("a track id appears twice in one frame")
    row = np.full(start[-1], -1)
    row[at] = np.arange(at.size)
    return _Cells(cell_track, start, cell_frame, row)


def _fill_gaps(
    present: np.ndarray,
    max_gap: int,
    score_scale: float,
    time: np.ndarray,
    center: np.ndarray,
    size: np.ndarray,
    yaw: np.ndarray,
    velocity: np.ndarray,
    score: np.ndarray,
) -> np.ndarray:
    """Fill, in place, the absent cells of gaps of at most ``max_gap`` frames; return their
    (C,) mask. Every track's first and last cells are present, so the boxes before and after a
    gap belong to its track."""
    index = np.arange(present.size)
    before = np.maximum.accumulate(np.where(present, index, -1))
    after = np.minimum.accumulate(np.where(present, index, present.size)[::-1])[::-1]
    fill = ~present & (after - before - 1 <= max_gap)
    p, q = before[fill], after[fill]
    w = (time[fill] - time[p]) / (time[q] - time[p])
    for values in (center, size, velocity):
        values[fill] = values[p] + w[:, None] * (values[q] - values[p])
    yaw[fill] = yaw[p] + w * wrap_angle(yaw[q] - yaw[p])
    score[fill] = score_scale * np.minimum(score[p], score[q])
    return fill


def _per_label(values: Mapping[str, float], label: np.ndarray, what: str) -> np.ndarray:
    """``values[class name of label]`` for every entry of ``label``."""
    known = class_names()
    table = np.array([values.get(name, np.nan) for name in known], dtype=np.float64)
    out = table[label]
    if np.isnan(out).any():
        missing = sorted({known[i] for i in label[np.isnan(out)]})
        raise ValueError(f"smoothing {what} has no value for {', '.join(missing)}")
    return out


def _smooth(
    cells: _Cells,
    is_matched: np.ndarray,
    time: np.ndarray,
    label: np.ndarray,
    center: np.ndarray,
    size: np.ndarray,
    yaw: np.ndarray,
    velocity: np.ndarray,
    params: SmoothingParams,
) -> None:
    """Smooth, in place, every track from its first matched cell to its last cell; sizes become
    the median over its matched cells. Tracks are batched by span length (powers of two), so
    padding at most doubles the work."""
    k = cells.start.size - 1
    index = np.arange(cells.track.size)
    first = np.full(k, cells.track.size)
    np.minimum.at(first, cells.track[is_matched], index[is_matched])
    smoothed = np.flatnonzero(first < cells.track.size)
    if not smoothed.size:
        return
    has = np.zeros(k, dtype=bool)
    has[smoothed] = True
    size[has[cells.track]] = _median(size[is_matched], cells.track[is_matched], k)[
        cells.track[has[cells.track]]
    ]
    length = cells.start[1:][smoothed] - first[smoothed]
    bucket = np.frexp(length - 1)[1]  # ceil(log2(length)), exactly
    xy_prior, z_prior, yaw_prior = (RATE_PRIOR_STD[c] for c in ("position", "z", "yaw"))
    for b in np.unique(bucket).tolist():
        sel = bucket == b
        n, span = int(sel.sum()), length[sel]
        steps = np.arange(int(span.max()))
        grid = first[smoothed[sel]][:, None] + np.minimum(steps, span[:, None] - 1)
        inside = steps < span[:, None]
        valid = is_matched[grid] & inside
        lab = label[grid[:, 0]]
        xy_q = _per_label(params.accel_noise, lab, "accel_noise")
        xy_r = _per_label(params.position_std, lab, "position_std")
        z = np.concatenate(
            [center[grid, 0], center[grid, 1], center[grid, 2], unwrap_masked(yaw[grid], valid)]
        )
        q = np.concatenate(
            [xy_q, xy_q, np.full(n, params.z_accel_noise),
             _per_label(params.yaw_accel_noise, lab, "yaw_accel_noise")]
        )  # fmt: skip
        r = np.concatenate(
            [xy_r, xy_r, np.full(n, params.z_std), _per_label(params.yaw_std, lab, "yaw_std")]
        )
        start_rate = np.concatenate([velocity[grid[:, 0]].T.ravel(), np.zeros(2 * n)])
        pos, rate = rts_constant_velocity(
            z, np.tile(valid, (4, 1)), np.tile(time[grid], (4, 1)), q, r,
            np.repeat([xy_prior, xy_prior, z_prior, yaw_prior], n), np.tile(span, 4), start_rate,
        )  # fmt: skip
        at = grid[inside]
        for c in range(3):
            center[at, c] = pos[c * n : (c + 1) * n][inside]
        yaw[at] = pos[3 * n :][inside]
        velocity[at, 0] = rate[:n][inside]
        velocity[at, 1] = rate[n : 2 * n][inside]


def _median(values: np.ndarray, track: np.ndarray, k: int) -> np.ndarray:
    """(K, D) median of each track's rows of ``values`` (N, D) (NaN for a track without rows)."""
    count = np.bincount(track, minlength=k)
    start = np.concatenate([[0], np.cumsum(count)])[:-1]
    lo = start + (count - 1) // 2
    hi = start + count // 2
    out = np.full((k, values.shape[1]), np.nan)
    some = count > 0
    for d in range(values.shape[1]):
        ordered = values[np.lexsort((values[:, d], track)), d]
        out[some, d] = 0.5 * (ordered[lo[some]] + ordered[hi[some]])
    return out
