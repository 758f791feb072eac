"""Pre-processing of a frame's detections: per-class score filter, then NMS.

NMS kinds: greedy (Scale-)NMS (:mod:`.nms`), Circle NMS, Gaussian Soft-NMS and CNMSMM's
hierarchical NMS (:mod:`.soft_nms`). Every component takes per-class settings keyed by class
name and works on :class:`easypoly.boxes.Boxes`; ``keep(boxes)`` gives the surviving indices,
the NMS kinds' ``select(boxes)`` those and the new scores (Soft-NMS; None otherwise), and
calling a component gives the surviving boxes.
"""

from easypoly.preprocess.nms import NMS, greedy_suppress, nms, warmup
from easypoly.preprocess.score_filter import ScoreFilter, score_filter
from easypoly.preprocess.soft_nms import CircleNMS, SoftNMS

__all__ = [
    "NMS",
    "CircleNMS",
    "ScoreFilter",
    "SoftNMS",
    "greedy_suppress",
    "nms",
    "score_filter",
    "warmup",
]
