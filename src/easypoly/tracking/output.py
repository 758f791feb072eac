"""Output stage: the rows the life-cycle shows, as boxes with track ids."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from easypoly.boxes import Boxes
from easypoly.tracking.groups import MotionGroups
from easypoly.tracking.table import TrackTable
from easypoly.tracks import TrackBoxes

__all__ = ["OutputStage"]


@dataclass(frozen=True, eq=False)
class OutputStage:
    """Reads boxes out of the table.

    Attributes:
        groups: the filter groups (centre, heading and velocity from the states).
        hits_tau: (n_classes,) by class id; where > 0 the output score is the track score
            times ``1 - exp(-hits / hits_tau)``.
        mean_weight: in [0, 1], the weight of the track's online average score in the output
            score, ``(1 - w) score + w mean_score``, before the ``hits_tau`` factor.
    """

    groups: MotionGroups
    hits_tau: np.ndarray
    mean_weight: float = 0.0
    _any_tau: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_any_tau", bool(np.any(self.hits_tau > 0.0)))

    def __call__(self, table: TrackTable, show: np.ndarray) -> TrackBoxes:
        """The tracks ``show`` (N,) bool; ``matched`` where the track was matched this frame
        (or born), with the index of its detection in the frame's input."""
        index = np.flatnonzero(show)
        rows = table.rows(index)
        cuts = np.searchsorted(index, table.bounds).tolist()
        center, yaw, velocity = self.groups.readout(rows, cuts)
        score = rows.score
        if self.mean_weight > 0.0:
            score = score + self.mean_weight * (rows.mean_score - score)
        if self._any_tau:
            tau = self.hits_tau[rows.label]
            on = tau > 0.0
            score = score * np.where(on, -np.expm1(-rows.hits / np.where(on, tau, 1.0)), 1.0)
        boxes = Boxes(center, rows.wlh, yaw, velocity, score, rows.label)
        matched = rows.misses == 0
        return TrackBoxes(boxes, rows.id, matched, np.where(matched, rows.det, -1))
