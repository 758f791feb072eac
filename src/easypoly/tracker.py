"""The online tracker: composes pre-processing, prediction, association, update and life-cycle.

``Tracker(config).step(timestamp, detections) -> TrackBoxes`` consumes one frame at a time;
``dt`` comes from the timestamps. Every live track of every class sits in one table of arrays
(no Python object per track), ordered by *filter group* (classes sharing one motion model
and noise, i.e. one :class:`~easypoly.filters.TrackFilter`), so that each group's tracks are
one contiguous slice: the motion state ``x`` (N, S_max) and covariance ``P`` (N, S_max, S_max)
are padded to the largest state of the configured models and each group predicts its slice in
place. The size filters (z, w, l, h ring buffers) and the life-cycle counters and scores are
columns of the same table, updated in place by one fused call each
(:func:`easypoly.filters.size.push_estimate`, :func:`easypoly.lifecycle.advance`), so births
and deaths re-index a handful of arrays and no per-frame state objects are built.
Association runs once per stage for the whole frame on the sparse gated same-class pairs:
classes never compete for a detection, so one solve equals the per-class solves, and pairs
whose detection and track have no other candidate are matched without the solver (see
:func:`_assign_pairs`). Dead tracks are removed every frame, so memory is bounded by the
number of live tracks.

Frame stages (``Tracker.stage_seconds`` accumulates their time):
``preprocess`` (score filter, NMS) -> ``predict`` -> ``cost`` (two stages) -> ``match`` ->
``update`` (Kalman + size filter) -> ``lifecycle`` (scores, births, deaths) -> ``output``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache

import numpy as np

from easypoly import _numba
from easypoly._numba import njit
from easypoly.association import get_matcher
from easypoly.boxes import Boxes, wrap_angle
from easypoly.classes import CLASS_ID, CLASS_NAMES
from easypoly.config.schema import TrackerConfig, for_class
from easypoly.errors import InputError
from easypoly.filters import SizeFilter, TrackFilter
from easypoly.filters.size import push_estimate
from easypoly.geometry.gating import candidate_pairs
from easypoly.geometry.registry import get_metric
from easypoly.lifecycle import advance
from easypoly.lifecycle.scores import UPDATE_MODES, predict_scores, update_scores
from easypoly.motion.base import MotionModel
from easypoly.preprocess import ScoreFilter
from easypoly.tracks import TrackBoxes

__all__ = ["STAGES", "Tracker"]

#: Names of the per-frame stages timed in :attr:`Tracker.stage_seconds`.
STAGES = ("preprocess", "predict", "cost", "match", "update", "lifecycle", "output")

_N_CLASSES = len(CLASS_NAMES)


@dataclass(frozen=True)
class _FilterGroup:
    """Classes sharing one motion filter (their tracks are predicted and updated together)."""

    class_ids: tuple[int, ...]
    filter: TrackFilter

    @property
    def state_dim(self) -> int:
        return self.filter.model.state_dim

    @property
    def coast_index(self) -> np.ndarray:
        """State indices of the acceleration and turn components (zeroed when coasting)."""
        kinds = self.filter.model.state_kinds
        return np.array([i for i, k in enumerate(kinds) if k in ("acc", "turn")], dtype=np.int64)

    @property
    def filters_box(self) -> bool:
        """The model filters the box's z, w, l, h (else the size filter's estimate is used)."""
        return self.filter.model.filters_box

    @property
    def offset_center(self) -> bool:
        """The model may keep another reference point than the box centre (it overrides
        ``center``: the Bicycle's CoG)."""
        return type(self.filter.model).center is not MotionModel.center


@dataclass(frozen=True)
class _StagePlan:
    """One association stage: metric index per class id, metrics, thresholds, gate (m)."""

    metric_of_class: np.ndarray  # (n_classes,) int64 index into ``metrics``
    metrics: tuple
    threshold: np.ndarray  # (n_classes,) largest allowed cost
    gate: float


def _per_class(values: dict[str, float], fill: float = np.nan) -> np.ndarray:
    out = np.full(_N_CLASSES, fill, dtype=np.float64)
    for name, value in values.items():
        out[CLASS_ID[name]] = value
    return out


def _stage_plan(metric, threshold, gate: float, classes: tuple[str, ...]) -> _StagePlan:
    names = metric.resolve(classes)
    metrics = tuple(get_metric(m) for m in sorted(set(names.values())))
    index = {m.name: i for i, m in enumerate(metrics)}
    metric_of_class = np.zeros(_N_CLASSES, dtype=np.int64)
    for name, m in names.items():
        metric_of_class[CLASS_ID[name]] = index[m]
    return _StagePlan(metric_of_class, metrics, _per_class(threshold.resolve(classes)), gate)


def _matchers(value, classes: tuple[str, ...]):
    """The matcher name when every class uses the same, else ``((name, (n_classes,) bool of
    the class ids using it), ...)``."""
    names = {name: for_class(value, name) for name in classes}
    if len(set(names.values())) == 1:
        return next(iter(names.values()))
    out = []
    for matcher in sorted(set(names.values())):
        of_class = np.zeros(_N_CLASSES, dtype=bool)
        of_class[[CLASS_ID[c] for c, m in names.items() if m == matcher]] = True
        out.append((matcher, of_class))
    return tuple(out)


def _filter_groups(config: TrackerConfig) -> tuple[_FilterGroup, ...]:
    """Classes grouped by equal motion filters: each group is one batch."""
    groups: dict[TrackFilter, list[int]] = {}
    for name in config.classes:
        track_filter = config.filter.track_filter(config.motion.build(name))
        groups.setdefault(track_filter, []).append(CLASS_ID[name])
    return tuple(_FilterGroup(tuple(ids), f) for f, ids in groups.items())


def _size_filters(config: TrackerConfig) -> tuple[tuple[SizeFilter, ...], np.ndarray]:
    """The distinct size filters and the index of each class id's filter (-1: not tracked)."""
    filters: dict[SizeFilter, int] = {}
    of_class = np.full(_N_CLASSES, -1, dtype=np.int64)
    for name in config.classes:
        of_class[CLASS_ID[name]] = filters.setdefault(config.filter.size_filter(name), len(filters))
    return tuple(filters), of_class


def _assign_pairs(
    ia: np.ndarray,
    ib: np.ndarray,
    cost: np.ndarray,
    allowed: np.ndarray,
    shape: tuple[int, int],
    group: np.ndarray | None = None,
) -> np.ndarray:
    """Indices into the candidate pairs ``(ia, ib, cost)`` (K,) of the optimal assignment over
    the ``allowed`` (K,) ones: maximum cardinality, then minimum total cost (the semantics of
    :func:`easypoly.association.hungarian` on the (D, T) matrix ``shape``).

    A pair whose detection and track have no other allowed pair is a connected piece of its
    own and is always matched; only the rest goes to the solver, with the same finite
    sentinel for forbidden pairs as the association module. ``group`` (K,), e.g. the class of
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


@njit(boundscheck=False)
def _rebuild_kernel(keep, group, new_group, n_groups, x, P, buf, f, i, bx, bP, bbuf, bf, bi):
    """numba twin of the numpy path of :meth:`Tracker._rebuild` on 2-D views of the table
    fields (old rows, then birth rows): the new fields and the group bounds (n_groups + 1,)."""
    n_old, k = keep.shape[0], new_group.shape[0]
    bounds = np.zeros(n_groups + 1, dtype=np.int64)
    for r in range(n_old):
        if keep[r]:
            bounds[group[r] + 1] += 1
    for r in range(k):
        bounds[new_group[r] + 1] += 1
    for g in range(n_groups):
        bounds[g + 1] += bounds[g]
    src = np.empty(bounds[n_groups], dtype=np.int64)
    pos = bounds[:n_groups].copy()
    for r in range(n_old):
        if keep[r]:
            src[pos[group[r]]] = r
            pos[group[r]] += 1
    for r in range(k):
        src[pos[new_group[r]]] = n_old + r
        pos[new_group[r]] += 1
    return (
        _take_rows(x, bx, src),
        _take_rows(P, bP, src),
        _take_rows(buf, bbuf, src),
        _take_rows(f, bf, src),
        _take_rows(i, bi, src),
        bounds,
    )


@njit(boundscheck=False)
def _take_rows(old, new, src):
    """Rows ``src`` of ``old`` stacked on ``new`` (2-D arrays with equal columns)."""
    n_old = old.shape[0]
    out = np.empty((src.shape[0], old.shape[1]), dtype=old.dtype)
    for r in range(src.shape[0]):
        q = src[r]
        if q < n_old:
            out[r] = old[q]
        else:
            out[r] = new[q - n_old]
    return out


# Columns of the track table's float block "f" and int block "i".
_Q, _R, _SIZE, _LENGTH = 0, 1, slice(2, 6), 4  # Q / R scales, size estimate z, w, l, h
_Z, _WLH = slice(2, 3), slice(3, 6)  # the size estimate's z and w, l, h
_SCORE, _MEAN = 6, 7  # life-cycle score and its online average
_COUNT, _HEAD, _ID, _LABEL, _GROUP = 0, 1, 2, 3, 4  # size buffer fill / head, id, class, group
_HITS, _MISSES, _AGE, _CONFIRMED = 5, 6, 7, 8  # life-cycle counters, confirmed (0 / 1)
_DET = 9  # input index (in its frame) of the detection last matched to the track
_N_FLOAT, _N_INT = 8, 10


class Tracker:
    """Online multi-class 3D tracker (see the module docstring for the stages).

    Args:
        config: a :class:`~easypoly.config.schema.TrackerConfig` (e.g. ``load_config("easypoly")``).
        stage_clock: the clock that times the stages (seconds; default wall time,
            ``time.perf_counter``; ``time.process_time`` gives CPU time).

    Attributes:
        stage_seconds: seconds (of ``stage_clock``) spent in each stage of :data:`STAGES` since
            construction.
        num_ids_issued: number of track ids handed out since the last :meth:`reset`
            (ids are ``0 .. num_ids_issued - 1``).
    """

    def __init__(
        self, config: TrackerConfig, *, stage_clock: Callable[[], float] = time.perf_counter
    ) -> None:
        self.config = config
        self._clock = stage_clock
        classes = config.classes
        pre = config.preprocess
        self._score_transform = pre.score_transform
        self._class_enabled = np.zeros(_N_CLASSES, dtype=bool)
        self._class_enabled[[CLASS_ID[c] for c in classes]] = True
        self._score_filter = pre.score_filter(classes)
        self._nms = pre.nms_filter(classes)
        self._groups = _filter_groups(config)
        self._group_of_class = np.full(_N_CLASSES, -1, dtype=np.int64)
        for g, group in enumerate(self._groups):
            self._group_of_class[list(group.class_ids)] = g
        self._state_dim = max(g.state_dim for g in self._groups)
        self._size_filters, self._size_of_class = _size_filters(config)
        self._window = max(f.window for f in self._size_filters)
        self._window_of_class = np.ones(_N_CLASSES, dtype=np.int64)
        tracked = self._size_of_class >= 0
        windows = np.array([f.window for f in self._size_filters])
        self._window_of_class[tracked] = windows[self._size_of_class[tracked]]
        means = np.array([f.mode == "mean" for f in self._size_filters])
        self._mean_of_class = np.zeros(_N_CLASSES, dtype=bool)
        self._mean_of_class[tracked] = means[self._size_of_class[tracked]]
        yaw_index = {g.filter.model.yaw_index for g in self._groups}
        self._yaw_index = yaw_index.pop() if len(yaw_index) == 1 else -1  # -1: per group
        # every model reads the heading the base way: the output wraps it for all rows at once
        self._shared_yaw = self._yaw_index >= 0 and all(
            type(g.filter.model).yaw is MotionModel.yaw for g in self._groups
        )
        self._measure_velocity = config.motion.measure_velocity
        self._coast = config.motion.coast
        self._hits_tau = config.lifecycle.hits_tau

        assoc = config.association
        self._matcher1 = _matchers(assoc.matcher, classes)
        self._stage1 = _stage_plan(
            assoc.stage1.metric, assoc.stage1.threshold, assoc.stage1.gate_distance, classes
        )
        self._stage2 = None
        if assoc.stage2.enabled:
            self._stage2 = _stage_plan(
                assoc.stage2.metric, assoc.stage2.threshold, assoc.stage2.gate_distance, classes
            )
            self._matcher2 = assoc.stage2.matcher or self._matcher1
        low = assoc.low_score
        self._low = self._low_filter = None
        if low.enabled:
            self._low = _stage_plan(low.metric, low.threshold, low.gate_distance, classes)
            self._low_filter = ScoreFilter(low.min_score.resolve(classes))
            self._matcher_low = _matchers(low.matcher, classes) if low.matcher else self._matcher1

        # life-cycle parameters: the per-class ones as tables by class id (looked up by label
        # each frame), the others from any class's LifecycleParams
        params = {CLASS_ID[c]: config.lifecycle.params(c) for c in classes}
        self._life_params = next(iter(params.values()))
        self._max_age = np.ones(_N_CLASSES, dtype=np.int64)
        self._decay = np.zeros(_N_CLASSES)
        self._death_threshold = np.full(_N_CLASSES, -np.inf)
        self._min_hit = np.ones(_N_CLASSES, dtype=np.int64)
        self._punish_num = np.zeros(_N_CLASSES, dtype=np.int64)
        update_code = np.zeros(_N_CLASSES, dtype=np.int64)
        for cid, p in params.items():
            self._max_age[cid] = p.max_age
            self._decay[cid] = p.decay
            self._death_threshold[cid] = p.death_threshold
            self._min_hit[cid] = p.min_hit
            self._punish_num[cid] = p.punish_num
            update_code[cid] = UPDATE_MODES.index(p.update_mode)
        # classes disagreeing on min_hit: confirmed here after advance (which then never
        # confirms); on the score update: the tracker computes the updated scores and advance
        # copies them ("detection")
        codes = {int(update_code[cid]) for cid in params}
        self._update_code = update_code if len(codes) > 1 else None
        self._per_class_min_hit = len({p.min_hit for p in params.values()}) > 1
        if self._update_code is not None:
            self._life_params = replace(self._life_params, update_mode="detection")
        if self._per_class_min_hit:
            self._life_params = replace(self._life_params, min_hit=np.iinfo(np.int64).max)
        # int columns of a new track by class id, [unconfirmed, confirmed] at birth
        row = np.zeros((_N_CLASSES, _N_INT), dtype=np.int64)
        row[:, _COUNT] = row[:, _HITS] = 1
        row[:, _HEAD] = 1 % self._window_of_class
        row[:, _LABEL] = np.arange(_N_CLASSES)
        row[:, _GROUP] = self._group_of_class
        self._birth_ints = (row, row.copy())
        self._birth_ints[1][:, _CONFIRMED] = 1
        self.stage_seconds = dict.fromkeys(STAGES, 0.0)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget every track and the clock; ids start again at 0."""
        s, k = self._state_dim, self._window
        self._t: dict[str, np.ndarray] = {
            "x": np.zeros((0, s)),  # motion state, padded to S_max
            "P": np.zeros((0, s, s)),
            "size_buf": np.zeros((0, k, 4)),  # size filter ring buffers of z, w, l, h
            "f": np.zeros((0, _N_FLOAT)),  # float columns _Q .. _MEAN
            "i": np.zeros((0, _N_INT), dtype=np.int64),  # int columns _COUNT .. _DET
        }
        self._bounds = [0] * (len(self._groups) + 1)  # group g owns rows bounds[g]:bounds[g+1]
        self._next_id = 0
        self._frame_index = 0
        self._last_time: float | None = None

    @property
    def num_ids_issued(self) -> int:
        return self._next_id

    @property
    def num_tracks(self) -> int:
        """Live tracks (tentative ones included)."""
        return int(self._t["i"].shape[0])

    def state_nbytes(self) -> int:
        """Bytes held by the live-track arrays (bounded by the number of live tracks)."""
        return sum(a.nbytes for a in self._t.values())

    # ------------------------------------------------------------------ frame
    def step(self, timestamp: float, detections: Boxes) -> TrackBoxes:
        """Track one frame: detections at ``timestamp`` (s) -> the frame's output tracks.

        Raises:
            InputError: the timestamp does not increase, or a detection has a non-finite value.
        """
        clock = self._clock
        t0 = clock()
        dt = 0.0 if self._last_time is None else float(timestamp) - self._last_time
        if self._last_time is not None and not dt > 0.0:
            raise InputError(
                f"timestamps must increase: {timestamp} after {self._last_time} (frame "
                f"{self._frame_index})"
            )
        dets, det7, n_high = self._preprocess(detections)
        t1 = clock()
        if dt > 0.0:
            self._predict(dt)
        t2 = clock()
        trk7 = self._track_box7()
        trk_label = self._t["i"][:, _LABEL]
        n_det, n_trk = det7.shape[0], trk7.shape[0]
        high_label = dets.label[:n_high]
        pairs1 = self._cost(self._stage1, det7[:n_high], trk7, high_label, trk_label)
        t3 = clock()
        m_det, m_trk = self._match(
            pairs1, self._stage1, self._matcher1, high_label, (n_high, n_trk)
        )
        t_cost = t3 - t2
        t_match = clock() - t3
        later = []  # stage 2: what stage 1 left; low-score stage: the kept low-score detections
        if self._stage2 is not None and m_det.size < min(n_high, n_trk):
            free_d = np.ones(n_high, dtype=bool)
            free_d[m_det] = False
            later.append((self._stage2, self._matcher2, np.flatnonzero(free_d)))
        if self._low is not None and n_high < n_det:
            later.append((self._low, self._matcher_low, np.arange(n_high, n_det)))
        for plan, matcher, ud in later:
            if m_trk.size == n_trk:
                break
            t4 = clock()
            free_t = np.ones(n_trk, dtype=bool)
            free_t[m_trk] = False
            ut = np.flatnonzero(free_t)
            ud_label = dets.label[ud]
            pairs = self._cost(plan, det7[ud], trk7[ut], ud_label, trk_label[ut])
            t5 = clock()
            d2, k2 = self._match(pairs, plan, matcher, ud_label, (ud.size, ut.size))
            m_det = np.concatenate([m_det, ud[d2]])
            m_trk = np.concatenate([m_trk, ut[k2]])
            t_cost += t5 - t4
            t_match += clock() - t5
        t6 = clock()
        self._update(dets, det7, m_det, m_trk)
        t7 = clock()
        show = self._lifecycle(dets, det7, m_det, m_trk, n_high)
        t8 = clock()
        out = self._output(show)
        t9 = clock()
        self._last_time = float(timestamp)
        self._frame_index += 1
        sec = self.stage_seconds
        sec["preprocess"] += t1 - t0
        sec["predict"] += t2 - t1
        sec["cost"] += t_cost
        sec["match"] += t_match
        sec["update"] += t7 - t6
        sec["lifecycle"] += t8 - t7
        sec["output"] += t9 - t8
        return out

    # ------------------------------------------------------------------ stages
    def _preprocess(self, boxes: Boxes) -> tuple[Boxes, np.ndarray, int]:
        """Known classes, score transform, score filter, NMS. Returns the boxes, their (D, 7)
        box7 array and the number H of boxes that passed the score filter: those come first,
        then (with the low-score stage) the kept boxes below it, each part sorted by class id.
        NMS runs over both parts together; a low-score box never suppresses a passing one."""
        if self._score_transform == "sigmoid":
            boxes = boxes.replace(score=1.0 / (1.0 + np.exp(-boxes.score)))
        passed = self._score_filter.mask(boxes)
        wanted = passed if self._low_filter is None else passed | self._low_filter.mask(boxes)
        keep = np.flatnonzero(self._class_enabled[boxes.label] & wanted)
        if self._nms is not None and keep.size > 1:
            keep = keep[self._nms.keep(boxes.take(keep))]
        low = ~passed[keep]
        keep = keep[np.lexsort((boxes.label[keep], low))]
        n_high = int(keep.size - low.sum())
        self._det_source = keep  # input index of each kept detection
        boxes = boxes.take(keep)
        det7 = boxes.box7()
        if not (np.isfinite(det7).all() and np.isfinite(boxes.velocity).all()):
            raise InputError(f"frame {self._frame_index}: a detection has a non-finite value")
        return boxes, det7, n_high

    def _slices(self):
        """``(group, start, stop)`` of every non-empty group slice of the table."""
        b = self._bounds
        return [(g, b[i], b[i + 1]) for i, g in enumerate(self._groups) if b[i + 1] > b[i]]

    def _predict(self, dt: float) -> None:
        """Propagate the motion state of every track by ``dt`` seconds, group by group; with
        ``motion.coast``, tracks missed in the last frame first lose their acceleration and
        turn (yaw rate, slip) states, so that they coast at constant velocity."""
        t = self._t
        x, P, f = t["x"], t["P"], t["f"]
        missed = t["i"][:, _MISSES] > 0 if self._coast else None
        for group, a, b in self._slices():
            s = group.state_dim
            if missed is not None and group.coast_index.size:
                rows = a + np.flatnonzero(missed[a:b])
                x[rows[:, None], group.coast_index] = 0.0
            x[a:b, :s], P[a:b, :s, :s], f[a:b, _Q] = group.filter.predict(
                x[a:b, :s], P[a:b, :s, :s], dt, f[a:b, _Q], f[a:b, _LENGTH]
            )
            if group.filters_box:
                f[a:b, _SIZE] = group.filter.model.box_size(x[a:b, :s])

    def _track_box7(self) -> np.ndarray:
        """(N, 7) predicted boxes of the tracks: state centre and yaw, size filter z, w, l, h."""
        t = self._t
        out = np.empty((self.num_tracks, 7))
        out[:, :2] = t["x"][:, :2]
        out[:, 2:6] = t["f"][:, _SIZE]
        if self._yaw_index >= 0:
            out[:, 6] = t["x"][:, self._yaw_index]
        for group, a, b in self._slices():
            model = group.filter.model
            if self._yaw_index < 0:
                out[a:b, 6] = t["x"][a:b, model.yaw_index]
            if group.offset_center:
                s = group.state_dim
                out[a:b, :2] = model.center(t["x"][a:b, :s], t["f"][a:b, _LENGTH])
        return out

    def _cost(
        self,
        plan: _StagePlan,
        det7: np.ndarray,
        trk7: np.ndarray,
        det_label: np.ndarray,
        trk_label: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Same-class pairs within the gate: detection rows ``ia``, track rows ``ib`` and their
        costs ``1 - similarity`` (K,) each; None when no pair is within the gate."""
        if det7.shape[0] == 0 or trk7.shape[0] == 0:
            return None
        ia, ib = candidate_pairs(
            det7, trk7, max_dist=plan.gate, labels_a=det_label, labels_b=trk_label
        )
        if ia.size == 0:
            return None
        if len(plan.metrics) == 1:
            metric = plan.metrics[0]
            return ia, ib, 1.0 - metric.to_similarity(metric.pairs(det7, trk7, ia, ib))
        cost = np.empty(ia.size)
        which = plan.metric_of_class[det_label[ia]]
        for i, metric in enumerate(plan.metrics):
            sel = np.flatnonzero(which == i)
            if sel.size:
                a, b = ia[sel], ib[sel]
                cost[sel] = 1.0 - metric.to_similarity(metric.pairs(det7, trk7, a, b))
        return ia, ib, cost

    def _match(
        self,
        pairs: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        plan: _StagePlan,
        matcher: str,
        det_label: np.ndarray,
        shape: tuple[int, int],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Matched ``(detection rows, track columns)`` of the (D, T) problem ``shape`` whose
        allowed pairs are ``pairs`` (every other pair is forbidden).

        Cross-class pairs are never candidates, so the classes are independent sub-problems and
        one solve gives the union of the per-class solutions. Thresholds are per class: for
        DTO they filter the optimal assignment afterwards (paper eq. 3), for the other
        matchers they forbid pairs before solving. Hungarian and DTO solve the optimal
        assignment (:func:`_assign_pairs`, by connected pieces); other matchers get the dense
        (D, T) cost matrix with ``inf`` for forbidden pairs.
        """
        if pairs is None:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        if not isinstance(matcher, str):  # per-class matchers: one solve per matcher
            ia, ib, cost = pairs
            parts = []
            for name, of_class in matcher:
                sel = np.flatnonzero(of_class[det_label[ia]])
                if sel.size:
                    sub = (ia[sel], ib[sel], cost[sel])
                    parts.append(self._match(sub, plan, name, det_label, shape))
            if not parts:
                return self._match(None, plan, "hungarian", det_label, shape)
            return np.concatenate([d for d, _ in parts]), np.concatenate([k for _, k in parts])
        ia, ib, cost = pairs
        pair_class = det_label[ia]
        tau = plan.threshold[pair_class]
        if matcher == "dto":  # per class: the optimal assignment, then the class's threshold
            k = _assign_pairs(ia, ib, cost, np.isfinite(cost), shape, pair_class)
            k = k[cost[k] <= tau[k]]
            return ia[k], ib[k]
        with np.errstate(invalid="ignore"):
            allowed = np.isfinite(cost) & (cost <= tau)
        if matcher == "hungarian":
            k = _assign_pairs(ia, ib, cost, allowed, shape, pair_class)
            return ia[k], ib[k]
        dense = np.full(shape, np.inf)
        dense[ia[allowed], ib[allowed]] = cost[allowed]
        result = get_matcher(matcher)(dense, np.inf)
        return result.matches[:, 0], result.matches[:, 1]

    def _update(self, dets: Boxes, det7: np.ndarray, m_det: np.ndarray, m_trk: np.ndarray):
        """Kalman update of the matched tracks and push their detections into the size filter."""
        if m_det.size == 0:
            return
        t = self._t
        order = np.argsort(m_trk)
        m_trk, m_det = m_trk[order], m_det[order]
        t["i"][m_trk, _DET] = self._det_source[m_det]
        cuts = np.searchsorted(m_trk, self._bounds).tolist()
        z_all = self._measurement(det7, dets.velocity, m_det)
        score_all = dets.score[m_det]
        x, P, f = t["x"], t["P"], t["f"]
        for i, group in enumerate(self._groups):
            c0, c1 = cuts[i], cuts[i + 1]
            if c1 == c0:
                continue
            rows = m_trk[c0:c1]
            s = group.state_dim
            full = s == self._state_dim  # plain row indexing is faster than rows + slices
            xs, Ps = (x[rows], P[rows]) if full else (x[rows, :s], P[rows, :s, :s])
            z = z_all[c0:c1]
            if group.filters_box:  # its own measurement, with z, w, l, h
                z = group.filter.model.measurement(det7[m_det[c0:c1]], dets.velocity[m_det[c0:c1]])
            result, r_scale = group.filter.update(
                xs, Ps, z, score_all[c0:c1], f[rows, _R], length=f[rows, _LENGTH]
            )
            if full:
                x[rows], P[rows] = result.x, result.P
            else:
                x[rows, :s], P[rows, :s, :s] = result.x, result.P
            f[rows, _R] = r_scale
        ints = t["i"]
        label = ints[m_trk, _LABEL]
        f[m_trk, _SIZE] = push_estimate(
            t["size_buf"],
            ints[:, _COUNT],
            ints[:, _HEAD],
            m_trk,
            det7[m_det, 2:6],
            self._window_of_class[label],
            self._mean_of_class[label],
        )
        for i, group in enumerate(self._groups):  # models that filter z, w, l, h themselves
            if group.filters_box and cuts[i + 1] > cuts[i]:
                rows = m_trk[cuts[i] : cuts[i + 1]]
                f[rows, _SIZE] = group.filter.model.box_size(x[rows, : group.state_dim])

    def _measurement(self, det7: np.ndarray, velocity: np.ndarray, rows: np.ndarray):
        """(K, M) measurements ``[x, y, vx, vy, yaw]`` (or ``[x, y, yaw]``) of detections."""
        if self._measure_velocity:
            return np.concatenate([det7[rows, :2], velocity[rows], det7[rows, 6:7]], axis=1)
        return det7[rows][:, [0, 1, 6]]

    def _lifecycle(
        self, dets: Boxes, det7: np.ndarray, m_det: np.ndarray, m_trk: np.ndarray, n_high: int
    ):
        """Scores, hits and misses, deaths (:func:`easypoly.lifecycle.advance`, in place on the
        table's columns) and births from the unmatched detections among the first ``n_high``
        (low-score detections never start tracks); returns the output mask over the table
        after the births."""
        t = self._t
        ints, floats = t["i"], t["f"]
        label = ints[:, _LABEL]
        det_scores = dets.score[m_det]
        if self._update_code is not None and m_trk.size:
            det_scores = self._updated_scores(floats[m_trk, _SCORE], det_scores, label[m_trk])
        dead = advance(
            ints[:, _HITS],
            ints[:, _MISSES],
            ints[:, _AGE],
            ints[:, _CONFIRMED],
            floats[:, _SCORE],
            floats[:, _MEAN],
            m_trk,
            det_scores,
            self._life_params,
            decay=self._decay[label],
            max_age=self._max_age[label],
            death_threshold=self._death_threshold[label],
        )
        if self._per_class_min_hit:
            ints[:, _CONFIRMED] |= ints[:, _HITS] >= self._min_hit[label]
        free = np.zeros(det7.shape[0], dtype=bool)
        free[:n_high] = True
        free[m_det] = False
        new = np.flatnonzero(free)
        if new.size or dead.any():
            self._rebuild(~dead, self._births(dets, det7, new))
        ints = t["i"]
        punish_num = self._punish_num[ints[:, _LABEL]]
        return (ints[:, _CONFIRMED] != 0) & (ints[:, _MISSES] <= punish_num)

    def _updated_scores(self, score: np.ndarray, det_scores: np.ndarray, label: np.ndarray):
        """Scores (M,) of matched tracks with the score update mode of their class, from their
        scores before this frame's prediction (M,) and their detections' scores (M,)."""
        predicted = predict_scores(score, self._decay[label], self._life_params.predict_mode)
        code = self._update_code[label]
        out = np.empty_like(predicted)
        for c, mode in enumerate(UPDATE_MODES):
            sel = code == c
            if sel.any():
                out[sel] = update_scores(predicted[sel], det_scores[sel], mode)
        return out

    def _births(self, dets: Boxes, det7: np.ndarray, new: np.ndarray) -> dict[str, np.ndarray]:
        """Table rows (one array per table field) of the tracks started from detections ``new``."""
        k = new.size
        s, w = self._state_dim, self._window
        label = dets.label[new]
        group = self._group_of_class[label]
        one = k > 0 and group.min() == group.max()
        if one and self._groups[group[0]].state_dim == s:  # no padding: init's arrays as they are
            x, P, _, _ = self._groups[group[0]].filter.init(det7[new], dets.velocity[new])
        else:
            x = np.zeros((k, s))
            P = np.zeros((k, s, s))
            for g in [int(group[0])] if one else np.unique(group).tolist():
                sel = slice(None) if one else np.flatnonzero(group == g)
                rows = new[sel]
                track_filter = self._groups[g].filter
                n = track_filter.model.state_dim
                x[sel, :n], P[sel, :n, :n], _, _ = track_filter.init(
                    det7[rows], dets.velocity[rows]
                )
        size = det7[new, 2:6]
        buf = np.full((k, w, 4), np.nan)
        buf[:, 0] = size
        score = dets.score[new]
        floats = np.ones((k, _N_FLOAT))
        floats[:, _SIZE] = size
        floats[:, _SCORE : _MEAN + 1] = score[:, None]
        min_hit = self._min_hit[label]
        warm = self._life_params.warmup & (self._frame_index < min_hit)
        ints = self._birth_ints[0][label]
        ints[:, _CONFIRMED] = (min_hit <= 1) | warm
        ints[:, _ID] = np.arange(self._next_id, self._next_id + k)
        ints[:, _DET] = self._det_source[new]
        self._next_id += k
        return {"x": x, "P": P, "size_buf": buf, "f": floats, "i": ints}

    def _rebuild(self, keep: np.ndarray, births: dict[str, np.ndarray]) -> None:
        """The table of the surviving rows ``keep`` (N,) and the ``births``, re-sorted by group
        (stable: survivors, then births, in order); group bounds updated."""
        t = self._t
        if _numba.enabled():
            s, w, n_old = self._state_dim, self._window, keep.size
            b = births
            *arrays, bounds = _rebuild_kernel(
                keep,
                t["i"][:, _GROUP],
                b["i"][:, _GROUP],
                len(self._groups),
                t["x"],
                t["P"].reshape(n_old, s * s),
                t["size_buf"].reshape(n_old, w * 4),
                t["f"],
                t["i"],
                b["x"],
                b["P"].reshape(-1, s * s),
                b["size_buf"].reshape(-1, w * 4),
                b["f"],
                b["i"],
            )
            x, P, buf, f, i = arrays
            n = x.shape[0]
            t.update(x=x, P=P.reshape(n, s, s), size_buf=buf.reshape(n, w, 4), f=f, i=i)
            self._bounds = bounds.tolist()
            return
        survivors = np.flatnonzero(keep)
        k = births["i"].shape[0]
        merged_group = np.concatenate([t["i"][survivors, _GROUP], births["i"][:, _GROUP]])
        order = np.argsort(merged_group, kind="stable")
        index = np.concatenate([survivors, np.arange(keep.size, keep.size + k)])[order]
        for name, value in t.items():
            t[name] = np.concatenate([value, births[name]])[index]
        groups = np.arange(len(self._groups) + 1)
        self._bounds = np.searchsorted(t["i"][:, _GROUP], groups).tolist()

    def _output(self, show: np.ndarray) -> TrackBoxes:
        """The tracks selected by the life-cycle's output rule, as boxes with ids."""
        t = self._t
        rows = np.flatnonzero(show)
        x = t["x"][rows]
        shared = self._shared_yaw
        yaw = wrap_angle(x[:, self._yaw_index]) if shared else np.empty(rows.size)
        velocity = np.empty((rows.size, 2))
        cuts = np.searchsorted(rows, self._bounds).tolist()
        floats = t["f"][rows]
        center = np.concatenate([x[:, :2], floats[:, _Z]], axis=1)
        for i, group in enumerate(self._groups):
            c0, c1 = cuts[i], cuts[i + 1]
            if c1 > c0:
                model = group.filter.model
                xs = x[c0:c1, : group.state_dim]
                if not shared:
                    yaw[c0:c1] = model.yaw(xs)
                velocity[c0:c1] = model.velocity(xs)
                if group.offset_center:
                    center[c0:c1, :2] = model.center(xs, floats[c0:c1, _LENGTH])
        ints = t["i"][rows]
        score = floats[:, _SCORE]
        if self._hits_tau > 0.0:
            score = score * -np.expm1(-ints[:, _HITS] / self._hits_tau)
        boxes = Boxes(center, floats[:, _WLH], yaw, velocity, score, ints[:, _LABEL])
        matched = ints[:, _MISSES] == 0
        return TrackBoxes(boxes, ints[:, _ID], matched, np.where(matched, ints[:, _DET], -1))
