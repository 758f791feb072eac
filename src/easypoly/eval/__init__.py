"""Evaluation: nuScenes metrics (:mod:`.nuscenes`), KITTI metrics (:mod:`.kitti`), bootstrap."""
