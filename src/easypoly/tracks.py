"""``TrackBoxes``: the tracker's output for one frame, boxes paired with track ids."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.boxes import Boxes


@dataclass(frozen=True, slots=True, eq=False)
class TrackBoxes:
    """N tracked boxes of one frame: ``boxes`` (Boxes, N rows), ``ids`` (N,) int64 track ids and
    ``matched`` (N,) bool, True where the box is the update by (or the birth from) a detection
    of this frame and False where it is a prediction only (default: all True); ``detection``
    (N,) int64, the index in this frame's input detections of that detection, -1 for
    predicted boxes (None: not known)."""

    boxes: Boxes
    ids: np.ndarray
    matched: np.ndarray | None = None
    detection: np.ndarray | None = None

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids)
        if ids.shape != (len(self.boxes),):
            raise ValueError(f"TrackBoxes.ids has shape {ids.shape}, expected ({len(self.boxes)},)")
        if ids.size and not np.issubdtype(ids.dtype, np.integer):
            raise ValueError(f"TrackBoxes.ids must be integers, got dtype {ids.dtype}")
        object.__setattr__(self, "ids", ids.astype(np.int64, copy=False))
        matched = np.ones(ids.shape, dtype=bool) if self.matched is None else self.matched
        matched = np.asarray(matched)
        if matched.shape != ids.shape or matched.dtype != np.bool_:
            raise ValueError(
                f"TrackBoxes.matched must be a bool array of shape {ids.shape}, got "
                f"{matched.dtype} {matched.shape}"
            )
        object.__setattr__(self, "matched", matched)
        if self.detection is not None:
            detection = np.asarray(self.detection)
            if detection.shape != ids.shape or not np.issubdtype(detection.dtype, np.integer):
                raise ValueError(
                    f"TrackBoxes.detection must be an int array of shape {ids.shape}, got "
                    f"{detection.dtype} {detection.shape}"
                )
            object.__setattr__(self, "detection", detection.astype(np.int64, copy=False))

    @classmethod
    def empty(cls) -> TrackBoxes:
        """A TrackBoxes with no rows."""
        return cls(Boxes.empty(), np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def take(self, index: np.ndarray | slice) -> TrackBoxes:
        """Rows selected by an integer index array, boolean mask or slice."""
        detection = None if self.detection is None else self.detection[index]
        return TrackBoxes(self.boxes.take(index), self.ids[index], self.matched[index], detection)
