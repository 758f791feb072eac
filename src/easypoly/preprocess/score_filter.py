"""Per-class score filter (SF): drop detections below their class's score threshold."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from easypoly.boxes import Boxes
from easypoly.preprocess._classes import per_class_array

__all__ = ["ScoreFilter", "score_filter"]


class ScoreFilter:
    """Keep boxes whose score is >= the threshold of their class (> with ``inclusive=False``,
    Fast-Poly's rule, which matters for a threshold of 0).

    ``thresholds``: class name -> minimum score; classes not listed use ``default``.
    """

    __slots__ = ("thresholds", "default", "inclusive", "_min_score")

    def __init__(
        self, thresholds: Mapping[str, float], default: float = 0.0, inclusive: bool = True
    ) -> None:
        self.thresholds = dict(thresholds)
        self.default = float(default)
        self.inclusive = bool(inclusive)
        self._min_score = per_class_array(self.thresholds, self.default, "thresholds")

    def __repr__(self) -> str:
        return (
            f"ScoreFilter(thresholds={self.thresholds!r}, default={self.default!r}, "
            f"inclusive={self.inclusive!r})"
        )

    def mask(self, boxes: Boxes) -> np.ndarray:
        """(N,) bool, True for the boxes that pass."""
        threshold = self._min_score[boxes.label]
        return boxes.score >= threshold if self.inclusive else boxes.score > threshold

    def keep(self, boxes: Boxes) -> np.ndarray:
        """Ascending int64 indices of the boxes that pass."""
        return np.flatnonzero(self.mask(boxes))

    def __call__(self, boxes: Boxes) -> Boxes:
        """The boxes that pass, in their original order."""
        return boxes.take(self.mask(boxes))


def score_filter(boxes: Boxes, thresholds: Mapping[str, float], default: float = 0.0) -> np.ndarray:
    """Ascending indices of the boxes with score >= their class's threshold (see ScoreFilter)."""
    return ScoreFilter(thresholds, default).keep(boxes)
