"""KITTI tracking I/O: labels, PointRCNN detections, results, calibration, frame conversion,
and the conversion to a nuScenes-format benchmark (:func:`export_benchmark`)."""

from easypoly.datasets.kitti.calib import KittiCalibration, read_calib
from easypoly.datasets.kitti.detection_files import (
    DETECTION_TYPE_NAMES,
    read_detection_dir,
    read_detections,
    sigmoid,
)
from easypoly.datasets.kitti.files import (
    KittiObjects,
    format_results,
    read_labels,
    read_results,
    read_seqmap,
    write_results,
)
from easypoly.datasets.kitti.frames import (
    CLASS_TO_KITTI_TYPE,
    KITTI_IMAGE_SIZE,
    KITTI_TYPE_TO_CLASS,
    camera_corners,
    camera_to_ground,
    ground_to_camera,
    objects_to_boxes,
    observation_angle,
    project_to_image,
)
from easypoly.datasets.kitti.nuscenes_export import export_benchmark

__all__ = [
    "CLASS_TO_KITTI_TYPE",
    "DETECTION_TYPE_NAMES",
    "KITTI_IMAGE_SIZE",
    "KITTI_TYPE_TO_CLASS",
    "KittiCalibration",
    "KittiObjects",
    "camera_corners",
    "camera_to_ground",
    "export_benchmark",
    "format_results",
    "ground_to_camera",
    "objects_to_boxes",
    "observation_angle",
    "project_to_image",
    "read_calib",
    "read_detection_dir",
    "read_detections",
    "read_labels",
    "read_results",
    "read_seqmap",
    "sigmoid",
    "write_results",
]
