"""nuScenes-format I/O without the devkit: dataroot tables, detections, tracking submissions."""

from easypoly.datasets.nuscenes.annotations import (
    TRACKING_CATEGORIES,
    GroundTruthFrame,
    category_to_tracking_name,
    load_ground_truth,
)
from easypoly.datasets.nuscenes.detections import DETECTION_CLASSES, Detections, read_detections
from easypoly.datasets.nuscenes.submission import (
    MAX_BOXES_PER_SAMPLE,
    config_path_for,
    submission_from_ground_truth,
    write_submission,
)
from easypoly.datasets.nuscenes.submission_reader import Submission, read_submission
from easypoly.datasets.nuscenes.tables import (
    PREDEFINED_SPLITS,
    TABLE_NAMES,
    SceneInfo,
    Split,
    custom_splits,
    load_split,
    load_table,
)

__all__ = [
    "DETECTION_CLASSES",
    "MAX_BOXES_PER_SAMPLE",
    "PREDEFINED_SPLITS",
    "TABLE_NAMES",
    "TRACKING_CATEGORIES",
    "Detections",
    "GroundTruthFrame",
    "SceneInfo",
    "Split",
    "Submission",
    "category_to_tracking_name",
    "config_path_for",
    "custom_splits",
    "load_ground_truth",
    "load_split",
    "load_table",
    "read_detections",
    "read_submission",
    "submission_from_ground_truth",
    "write_submission",
]
