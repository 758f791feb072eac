"""Prediction stage: every track's motion state propagated by its group's filter."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.tracking.groups import MotionGroups
from easypoly.tracking.table import TrackTable

__all__ = ["PredictStage"]


@dataclass(frozen=True, eq=False)
class PredictStage:
    """Predicts each group's slice of the table in place.

    Attributes:
        groups: the filter groups.
        coast: tracks missed in the last frame first lose their acceleration and turn (yaw
            rate, slip) states, so that they coast at constant velocity.
    """

    groups: MotionGroups
    coast: bool

    def __call__(self, table: TrackTable, dt: float) -> None:
        """Propagate the motion state (and Q scale) of every track by ``dt`` seconds; models
        that filter z, w, l, h also set the size estimate."""
        x, P = table.x, table.P
        q_scale, length, size = table.q_scale, table.length, table.size
        missed = table.misses > 0 if self.coast else None
        for group, a, b in self.groups.slices(table.bounds):
            s = group.state_dim
            if missed is not None and group.coast_index.size:
                rows = a + np.flatnonzero(missed[a:b])
                x[rows[:, None], group.coast_index] = 0.0
            x[a:b, :s], P[a:b, :s, :s], q_scale[a:b] = group.filter.predict(
                x[a:b, :s], P[a:b, :s, :s], dt, q_scale[a:b], length[a:b]
            )
            if group.filters_box:
                size[a:b] = group.model.box_size(x[a:b, :s])

    def boxes(self, table: TrackTable) -> np.ndarray:
        """(N, 7) predicted boxes of the tracks (:meth:`MotionGroups.track_boxes`)."""
        return self.groups.track_boxes(table)
