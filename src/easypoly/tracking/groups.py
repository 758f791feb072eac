"""Filter groups: the classes that share one motion filter, and how states map to boxes.

A :class:`FilterGroup` is one batch of the track table (its rows are one contiguous slice);
:class:`MotionGroups` holds every group of a tracker with the by-class lookups, and turns
states into boxes (centre, heading, velocity) and detections into states and measurements.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from easypoly.boxes import Box7, wrap_angle
from easypoly.filters import TrackFilter
from easypoly.motion.base import MotionModel
from easypoly.tracking.table import TrackRows, TrackTable

__all__ = ["FilterGroup", "MotionGroups"]


@dataclass(frozen=True)
class FilterGroup:
    """Classes sharing one motion filter (their tracks are predicted and updated together)."""

    class_ids: tuple[int, ...]
    filter: TrackFilter

    @property
    def model(self) -> MotionModel:
        return self.filter.model

    @cached_property
    def state_dim(self) -> int:
        return self.filter.model.state_dim

    @cached_property
    def coast_index(self) -> np.ndarray:
        """State indices of the acceleration and turn components (zeroed when coasting)."""
        kinds = self.filter.model.state_kinds
        return np.array([i for i, k in enumerate(kinds) if k in ("acc", "turn")], dtype=np.int64)

    @cached_property
    def filters_box(self) -> bool:
        """The model filters the box's z, w, l, h (else the size filter's estimate is used)."""
        return self.filter.model.filters_box

    @cached_property
    def offset_center(self) -> bool:
        """The model may keep another reference point than the box centre (it overrides
        ``center``: the Bicycle's CoG)."""
        return type(self.filter.model).center is not MotionModel.center


@dataclass(frozen=True, eq=False)
class MotionGroups:
    """Every filter group of a tracker, in table order.

    Attributes:
        groups: the groups; group g owns table rows ``bounds[g]:bounds[g + 1]``.
        group_of_class: (n_classes,) int64 group of each class id (-1: not tracked).
        measure_velocity: measurements are ``[x, y, vx, vy, yaw]`` (else ``[x, y, yaw]``).
    """

    groups: tuple[FilterGroup, ...]
    group_of_class: np.ndarray
    measure_velocity: bool

    @cached_property
    def state_dim(self) -> int:
        """S: the largest state of the groups (the table's state width)."""
        return max(g.state_dim for g in self.groups)

    @cached_property
    def yaw_index(self) -> int:
        """The state index of the heading when every model has the same, else -1."""
        yaw_index = {g.model.yaw_index for g in self.groups}
        return yaw_index.pop() if len(yaw_index) == 1 else -1

    @cached_property
    def shared_yaw(self) -> bool:
        """Every model reads the heading the base way: the output wraps it for all rows at once."""
        return self.yaw_index >= 0 and all(
            type(g.model).yaw is MotionModel.yaw for g in self.groups
        )

    def slices(self, bounds: list[int]) -> list[tuple[FilterGroup, int, int]]:
        """``(group, start, stop)`` of every non-empty group slice of a table's ``bounds``."""
        b = bounds
        return [(g, b[i], b[i + 1]) for i, g in enumerate(self.groups) if b[i + 1] > b[i]]

    def track_boxes(self, table: TrackTable) -> np.ndarray:
        """(N, 7) boxes of the tracks: state centre and yaw, the size estimate z, w, l, h."""
        x = table.x
        out = np.empty((len(table), 7))
        out[:, :2] = x[:, :2]
        out[:, 2:6] = table.size
        if self.yaw_index >= 0:
            out[:, 6] = x[:, self.yaw_index]
        for group, a, b in self.slices(table.bounds):
            model = group.model
            if self.yaw_index < 0:
                out[a:b, 6] = x[a:b, model.yaw_index]
            if group.offset_center:
                out[a:b, :2] = model.center(x[a:b, : group.state_dim], table.length[a:b])
        return out

    def measurement(self, det7: np.ndarray, velocity: np.ndarray, rows: np.ndarray):
        """(K, M) measurements ``[x, y, vx, vy, yaw]`` (or ``[x, y, yaw]``) of detections
        ``rows`` (K,) of ``det7`` (D, 7) and ``velocity`` (D, 2)."""
        if self.measure_velocity:
            return np.concatenate(
                [det7[rows, Box7.XY], velocity[rows], det7[rows, Box7.YAW][:, None]], axis=1
            )
        return det7[rows][:, [0, 1, 6]]

    def init(self, det7: np.ndarray, velocity: np.ndarray, label: np.ndarray):
        """(K, S) states and (K, S, S) covariances of tracks started from detections
        ``det7`` (K, 7), ``velocity`` (K, 2) with class ids ``label`` (K,)."""
        k, s = det7.shape[0], self.state_dim
        group = self.group_of_class[label]
        one = k > 0 and group.min() == group.max()
        if one and self.groups[group[0]].state_dim == s:  # no padding: init's arrays as they are
            x, P, _, _ = self.groups[group[0]].filter.init(det7, velocity)
            return x, P
        x = np.zeros((k, s))
        P = np.zeros((k, s, s))
        for g in [int(group[0])] if one else np.unique(group).tolist():
            sel = slice(None) if one else np.flatnonzero(group == g)
            track_filter = self.groups[g].filter
            n = track_filter.model.state_dim
            x[sel, :n], P[sel, :n, :n], _, _ = track_filter.init(det7[sel], velocity[sel])
        return x, P

    def readout(self, rows: TrackRows, cuts: list[int]):
        """Centres (K, 3), headings (K,) and velocities (K, 2) of the tracks ``rows`` (in group
        order, group g in rows ``cuts[g]:cuts[g + 1]``)."""
        x, length = rows.x, rows.length
        n = x.shape[0]
        shared = self.shared_yaw
        yaw = wrap_angle(x[:, self.yaw_index]) if shared else np.empty(n)
        velocity = np.empty((n, 2))
        center = np.concatenate([x[:, :2], rows.z], axis=1)
        for i, group in enumerate(self.groups):
            c0, c1 = cuts[i], cuts[i + 1]
            if c1 > c0:
                model = group.model
                xs = x[c0:c1, : group.state_dim]
                if not shared:
                    yaw[c0:c1] = model.yaw(xs)
                velocity[c0:c1] = model.velocity(xs)
                if group.offset_center:
                    center[c0:c1, :2] = model.center(xs, length[c0:c1])
        return center, yaw, velocity
