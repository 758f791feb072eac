"""The camera's view of the KITTI-derived benchmark: where a KITTI label could exist at all.

KITTI labels only the objects the left colour camera sees, so ground truth of the nuScenes-format
export (:mod:`~easypoly.datasets.kitti.nuscenes_export`) exists only inside the camera's
horizontal field of view. A track that leaves the view (a car overtaken, an oncoming car passing)
is coasted by any tracker that keeps unmatched tracks alive, and the evaluation counts each of
its boxes beyond the view edge as a false positive, although a 360-degree dataset would hold
the object there. Scored as it is, the benchmark punishes coasting, which nuScenes and other
360-degree datasets reward. :func:`crop_to_camera_view` removes the tracker boxes that lie
wholly outside the view before scoring, as the devkit's class-range filter removes the boxes
beyond the range it evaluates.

The view is the wedge ahead of the ego pose (the camera: x forward, y left) within
:data:`HALF_FOV_DEG` of its heading. A box is in view when any of its BEV corners is; the
angle is the widest edge of every KITTI calibration and image size (P2's focal length and
principal point: 707-722 px and 600-610 px, images 1224-1242 px wide: edges at 39.9 to 41.8
deg), so a dropped box is one no KITTI label could cover. Every ground-truth box of the
conversion is in view (the tests check this on the real labels).
"""

from __future__ import annotations

import numpy as np

from easypoly.boxes import Boxes, yaw_from_quaternion
from easypoly.datasets.nuscenes.tables import Split
from easypoly.pipeline.scene import SceneResult
from easypoly.tracks import TrackBoxes

__all__ = [
    "HALF_FOV_DEG",
    "crop_results",
    "crop_samples",
    "crop_to_camera_view",
    "in_camera_view",
]

#: half the camera's horizontal field of view (deg), rounded up over KITTI's calibrations
HALF_FOV_DEG = 42.0


def in_camera_view(
    boxes: Boxes, ego_translation: np.ndarray, ego_rotation: np.ndarray
) -> np.ndarray:
    """(N,) bool: the boxes with a BEV corner in the camera's view from the ego pose
    (``ego_translation`` (3,) m, ``ego_rotation`` (4,) quaternion ``w, x, y, z``)."""
    if len(boxes) == 0:
        return np.zeros(0, dtype=bool)
    yaw = float(yaw_from_quaternion(ego_rotation)[0])
    offset = boxes.corners_bev() - np.asarray(ego_translation, dtype=np.float64)[:2]
    c, s = np.cos(yaw), np.sin(yaw)
    ahead = c * offset[..., 0] + s * offset[..., 1]
    left = c * offset[..., 1] - s * offset[..., 0]
    visible = (ahead > 0.0) & (np.abs(left) < ahead * np.tan(np.deg2rad(HALF_FOV_DEG)))
    return visible.any(axis=1)


def crop_to_camera_view(tracks: TrackBoxes, ego_translation, ego_rotation) -> TrackBoxes:
    """The tracks of one sample whose boxes are in the camera's view (:func:`in_camera_view`)."""
    return tracks.take(in_camera_view(tracks.boxes, ego_translation, ego_rotation))


def _poses(split: Split) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {
        token: (scene.ego_translation[k], scene.ego_rotation[k])
        for scene in split.scenes
        for k, token in enumerate(scene.sample_tokens)
    }


def crop_results(results: list[SceneResult], split: Split) -> list[SceneResult]:
    """Every scene's tracks cropped to the camera's view at each sample's ego pose."""
    poses = _poses(split)
    return [
        SceneResult(
            r.name,
            r.sample_tokens,
            tuple(
                crop_to_camera_view(t, *poses[k])
                for k, t in zip(r.sample_tokens, r.tracks, strict=True)
            ),
            r.num_ids,
        )
        for r in results
    ]


def crop_samples(by_sample: dict[str, TrackBoxes], split: Split) -> dict[str, TrackBoxes]:
    """``{sample token: tracks}`` (a read submission's) cropped to the camera's view."""
    poses = _poses(split)
    return {k: crop_to_camera_view(t, *poses[k]) for k, t in by_sample.items()}
