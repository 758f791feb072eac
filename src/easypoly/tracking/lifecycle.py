"""Life-cycle stage: scores, hit and miss counters, deaths, births; the output rule."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.boxes import Box7
from easypoly.lifecycle import LifecycleParams, advance
from easypoly.lifecycle.scores import UPDATE_MODES, predict_scores, update_scores
from easypoly.tracking.groups import MotionGroups
from easypoly.tracking.stages import FrameDetections
from easypoly.tracking.table import TrackRows, TrackTable

__all__ = ["LifecycleStage", "birth_template"]


def birth_template(window_of_class: np.ndarray, group_of_class: np.ndarray) -> np.ndarray:
    """(n_classes, 10) int block of a new, unconfirmed track of each class id (no id yet):
    one hit, one size in its buffer, its class and filter group."""
    n = window_of_class.shape[0]
    rows = TrackRows.blank(n)
    rows.size_count[:] = 1
    rows.hits[:] = 1
    rows.size_head[:] = 1 % window_of_class
    rows.label[:] = np.arange(n)
    rows.group[:] = group_of_class
    return rows.ints


@dataclass(frozen=True, eq=False)
class LifecycleStage:
    """:func:`easypoly.lifecycle.advance` on the table's columns, per-class values looked up by
    class id, then births from the unmatched detections that passed the score filter.

    Attributes:
        groups: the filter groups (the births' initial states).
        params: the life-cycle parameters shared by every class.
        max_age, decay, death_threshold, min_hit, punish_num: (n_classes,) per-class values.
        update_code: (n_classes,) index into :data:`~easypoly.lifecycle.scores.UPDATE_MODES`
            of each class's score update, when the classes disagree (``params`` then copies
            the scores computed here: ``update_mode="detection"``); None when they agree.
        per_class_min_hit: the classes disagree on ``min_hit`` (confirmed here, after
            ``advance``, whose ``params.min_hit`` then never confirms).
        birth_ints: (n_classes, 10) :func:`birth_template`.
        window: the size buffers' slots.
    """

    groups: MotionGroups
    params: LifecycleParams
    max_age: np.ndarray
    decay: np.ndarray
    death_threshold: np.ndarray
    min_hit: np.ndarray
    punish_num: np.ndarray
    update_code: np.ndarray | None
    per_class_min_hit: bool
    birth_ints: np.ndarray
    window: int

    def __call__(
        self,
        table: TrackTable,
        dets: FrameDetections,
        m_det: np.ndarray,
        m_trk: np.ndarray,
        frame_index: int,
        first_id: int,
    ) -> tuple[TrackTable, np.ndarray, int]:
        """Advance every track, remove the dead and add the births (low-score detections never
        start tracks); returns the new table, its output mask (confirmed and missed for at most
        ``punish_num`` frames) and the number of births (ids ``first_id ..``)."""
        label = table.label
        det_scores = dets.boxes.score[m_det]
        if self.update_code is not None and m_trk.size:
            det_scores = self._updated_scores(table.score[m_trk], det_scores, label[m_trk])
        dead = advance(
            table.hits,
            table.misses,
            table.age,
            table.confirmed,
            table.score,
            table.mean_score,
            m_trk,
            det_scores,
            self.params,
            decay=self.decay[label],
            max_age=self.max_age[label],
            death_threshold=self.death_threshold[label],
        )
        if self.per_class_min_hit:
            table.confirmed[...] |= table.hits >= self.min_hit[label]
        free = np.zeros(dets.det7.shape[0], dtype=bool)
        free[: dets.n_high] = True
        free[m_det] = False
        new = np.flatnonzero(free)
        if new.size or dead.any():
            births = self._births(dets, new, frame_index, first_id)
            table = table.regroup(~dead, births, len(self.groups.groups))
        punish_num = self.punish_num[table.label]
        return table, (table.confirmed != 0) & (table.misses <= punish_num), new.size

    def _updated_scores(self, score: np.ndarray, det_scores: np.ndarray, label: np.ndarray):
        """Scores (M,) of matched tracks with the score update mode of their class, from their
        scores before this frame's prediction (M,) and their detections' scores (M,)."""
        predicted = predict_scores(score, self.decay[label], self.params.predict_mode)
        code = self.update_code[label]
        out = np.empty_like(predicted)
        for c, mode in enumerate(UPDATE_MODES):
            sel = code == c
            if sel.any():
                out[sel] = update_scores(predicted[sel], det_scores[sel], mode)
        return out

    def _births(
        self, dets: FrameDetections, new: np.ndarray, frame_index: int, first_id: int
    ) -> TrackTable:
        """Table rows of the tracks started from detections ``new`` (K,), ids from ``first_id``."""
        k = new.size
        label = dets.boxes.label[new]
        det7 = dets.det7[new]
        x, P = self.groups.init(det7, dets.boxes.velocity[new], label)
        min_hit = self.min_hit[label]
        warm = self.params.warmup & (frame_index < min_hit)
        ints = self.birth_ints[label]
        z_size, score = det7[:, Box7.Z_SIZE], dets.boxes.score[new]
        births = TrackTable.births(x, P, z_size, score, ints, self.window)
        births.confirmed[:] = (min_hit <= 1) | warm
        births.id[:] = np.arange(first_id, first_id + k)
        births.det[:] = dets.source[new]
        return births
