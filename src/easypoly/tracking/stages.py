"""The stage interfaces of one frame, the frame's detections, and the bundle a Tracker runs.

A :class:`~easypoly.tracking.tracker.Tracker` calls, per frame: ``preprocess`` (input boxes ->
:class:`FrameDetections`), ``predict`` (the table's states by dt, in place; then the tracks'
boxes), ``associate`` (detections x track boxes -> matched pairs), ``update`` (the matched
tracks' states, in place), ``lifecycle`` (scores, births, deaths -> the new table and the rows
to output) and ``output`` (those rows -> :class:`~easypoly.tracks.TrackBoxes`). Each protocol
below is one stage; :func:`easypoly.tracking.builder.build_stages` makes them from a config.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from easypoly.association.cascade import CascadeResult
from easypoly.boxes import Boxes
from easypoly.tracking.table import TrackTable
from easypoly.tracks import TrackBoxes

__all__ = [
    "Associator",
    "FrameDetections",
    "Lifecycle",
    "Output",
    "Predictor",
    "Preprocessor",
    "Stages",
    "Updater",
]


@dataclass(frozen=True, slots=True, eq=False)
class FrameDetections:
    """The detections of one frame after pre-processing.

    Attributes:
        boxes: D boxes: first the H that passed the score filter, then the kept low-score ones.
        det7: (D, 7) their ``[x, y, z, w, l, h, yaw]``.
        n_high: H.
        source: (D,) int64 index of each box in the frame's input.
    """

    boxes: Boxes
    det7: np.ndarray
    n_high: int
    source: np.ndarray


class Preprocessor(Protocol):
    def __call__(self, boxes: Boxes, frame_index: int) -> FrameDetections:
        """The frame's kept detections (``frame_index`` names the frame in errors)."""


class Predictor(Protocol):
    def __call__(self, table: TrackTable, dt: float) -> None:
        """Propagate every track's state by ``dt`` > 0 seconds, in place."""

    def boxes(self, table: TrackTable) -> np.ndarray:
        """(N, 7) boxes of the tracks' (predicted) states."""


class Associator(Protocol):
    def __call__(
        self,
        det7: np.ndarray,
        det_label: np.ndarray,
        n_high: int,
        trk7: np.ndarray,
        trk_label: np.ndarray,
        clock: Callable[[], float],
        start: float,
    ) -> CascadeResult:
        """Matched detection and track rows (see :class:`easypoly.association.Cascade`)."""


class Updater(Protocol):
    def __call__(
        self, table: TrackTable, dets: FrameDetections, m_det: np.ndarray, m_trk: np.ndarray
    ) -> None:
        """Update the tracks ``m_trk`` (M,) with the detections ``m_det`` (M,), in place."""


class Lifecycle(Protocol):
    def __call__(
        self,
        table: TrackTable,
        dets: FrameDetections,
        m_det: np.ndarray,
        m_trk: np.ndarray,
        frame_index: int,
        first_id: int,
    ) -> tuple[TrackTable, np.ndarray, int]:
        """Scores, counters, deaths and births (ids from ``first_id``): the new table, its
        (N',) bool output mask and the number of tracks born."""


class Output(Protocol):
    def __call__(self, table: TrackTable, show: np.ndarray) -> TrackBoxes:
        """The rows ``show`` (N,) bool as the frame's output boxes with ids."""


@dataclass(frozen=True, eq=False)
class Stages:
    """The components of a tracker, plus the table's shape (state size, size window, groups)."""

    preprocess: Preprocessor
    predict: Predictor
    associate: Associator
    update: Updater
    lifecycle: Lifecycle
    output: Output
    state_dim: int
    window: int
    n_groups: int
