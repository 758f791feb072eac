"""Pre-processing stage: known classes, score transform, score filter(s), NMS."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from easypoly.boxes import Boxes
from easypoly.classes import class_name
from easypoly.errors import InputError
from easypoly.preprocess import ScoreFilter
from easypoly.tracking.stages import FrameDetections

__all__ = ["PreprocessStage", "Selector"]


class Selector(Protocol):
    """An NMS (:meth:`easypoly.config.schema.PreprocessConfig.nms_filter`)."""

    def select(self, boxes: Boxes) -> tuple[np.ndarray, np.ndarray | None]:
        """Kept indices (K,) int64 into ``boxes`` and their new scores (K,), or None when the
        scores are unchanged."""


@dataclass(frozen=True, eq=False)
class PreprocessStage:
    """Keeps the boxes of tracked classes that pass the score filter (or, with the low-score
    stage, its lower filter), runs NMS over both parts together (a low-score box never
    suppresses a passing one) and orders them: the passing boxes first, then the low-score
    ones, each part by class id. A soft NMS's new scores replace the kept boxes' scores (the
    score filter's verdicts stand).

    Attributes:
        class_enabled: (n_classes,) bool, the tracked classes.
        score_filter: the score filter.
        low_filter: the low-score stage's filter (None: no low-score stage).
        nms: the NMS (``select(boxes) -> (kept indices, their new scores or None)``; None: off).
        sigmoid: map the scores through the sigmoid first (logit scores).
    """

    class_enabled: np.ndarray
    score_filter: ScoreFilter
    low_filter: ScoreFilter | None
    nms: Selector | None
    sigmoid: bool

    def __call__(self, boxes: Boxes, frame_index: int) -> FrameDetections:
        """The kept detections of a frame; ``InputError`` when one has a non-finite value or
        a class registered after the tracker was built (its tables do not cover it)."""
        if boxes.label.size and boxes.label.max() >= self.class_enabled.size:
            late = class_name(int(boxes.label.max()))
            raise InputError(
                f"frame {frame_index}: class {late!r} was registered after this tracker was "
                "built; build the tracker after registering it (or list it in the config)"
            )
        if self.sigmoid:
            boxes = boxes.replace(score=1.0 / (1.0 + np.exp(-boxes.score)))
        passed = self.score_filter.mask(boxes)
        wanted = passed if self.low_filter is None else passed | self.low_filter.mask(boxes)
        keep = np.flatnonzero(self.class_enabled[boxes.label] & wanted)
        if self.nms is not None and keep.size:  # soft kinds may drop a lone box too
            kept, scores = self.nms.select(boxes.take(keep))
            if scores is not None:
                score = boxes.score.copy()
                score[keep[kept]] = scores
                boxes = boxes.replace(score=score)
            keep = keep[kept]
        low = ~passed[keep]
        keep = keep[np.lexsort((boxes.label[keep], low))]
        n_high = int(keep.size - low.sum())
        boxes = boxes.take(keep)
        det7 = boxes.box7()
        if not (np.isfinite(det7).all() and np.isfinite(boxes.velocity).all()):
            raise InputError(f"frame {frame_index}: a detection has a non-finite value")
        return FrameDetections(boxes, det7, n_high, keep)
