"""The fast evaluator's arrays: the split's frames, box tables and the prepared evaluation input."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES

#: class name -> its ``label`` in the box tables (index into ``NUSCENES_TRACKING_CLASSES``)
CLASS_INDEX = {name: i for i, name in enumerate(NUSCENES_TRACKING_CLASSES)}


@dataclass(frozen=True, eq=False)
class Frames:
    """The split's samples, scene by scene in time order (F samples).

    ``tokens`` F sample tokens; ``scene`` (F,) scene index; ``timestamp`` (F,) int64 microseconds;
    ``ego_xy`` (F, 2) m, the LIDAR_TOP key-frame ego position.
    """

    tokens: list[str]
    scene: np.ndarray
    timestamp: np.ndarray
    ego_xy: np.ndarray


@dataclass(frozen=True, eq=False)
class BoxTable:
    """N boxes ordered by frame, then as the devkit orders them within a frame.

    ``frame`` (N,) int64 index into :class:`Frames`; ``xy`` (N, 2) m global centre; ``label``
    (N,) int64 index into ``NUSCENES_TRACKING_CLASSES``; ``track`` (N,) int64 track index, unique
    over the split (a track never spans two scenes); ``score`` (N,) float64 (the track's mean score
    for results, -1 for ground truth).
    """

    frame: np.ndarray
    xy: np.ndarray
    label: np.ndarray
    track: np.ndarray
    score: np.ndarray

    def __len__(self) -> int:
        return len(self.frame)

    def take(self, index: np.ndarray) -> BoxTable:
        """The boxes at ``index`` (indices or a boolean mask), in that order."""
        return BoxTable(
            frame=self.frame[index],
            xy=np.ascontiguousarray(self.xy[index]),
            label=self.label[index],
            track=self.track[index],
            score=self.score[index],
        )


@dataclass(frozen=True, eq=False)
class RawBoxes:
    """Boxes as read, before filtering: arrays as in :class:`BoxTable` plus ``xyz`` (N, 3) and
    ``num_pts`` (N,) (-1 when unknown)."""

    frame: np.ndarray
    xyz: np.ndarray
    label: np.ndarray
    track: np.ndarray
    score: np.ndarray
    num_pts: np.ndarray

    def table(self, index: np.ndarray) -> BoxTable:
        """The boxes at ``index`` (indices or a boolean mask) as a :class:`BoxTable`."""
        return BoxTable(
            frame=self.frame[index],
            xy=np.ascontiguousarray(self.xyz[index, :2]),
            label=self.label[index],
            track=self.track[index],
            score=self.score[index],
        )


@dataclass(frozen=True, eq=False)
class Prepared:
    """Everything the metric computation needs: frames, ground truth and results after filtering,
    mean scores and interpolation; ``meta`` is the submission's ``meta``."""

    frames: Frames
    gt: BoxTable
    pred: BoxTable
    meta: dict
