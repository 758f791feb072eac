"""Synthetic world: categories, attributes, road and traffic constants, :class:`WorldTruth`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: (nuScenes category, detection name or None, mean size w, l, h in m, relative size sd).
CATEGORIES: tuple[tuple[str, str | None, tuple[float, float, float], float], ...] = (
    ("vehicle.car", "car", (1.95, 4.62, 1.73), 0.08),
    ("vehicle.truck", "truck", (2.51, 6.93, 2.84), 0.15),
    ("vehicle.bus.rigid", "bus", (2.95, 11.19, 3.49), 0.06),
    ("vehicle.bus.bendy", "bus", (2.94, 17.5, 3.4), 0.04),
    ("vehicle.trailer", "trailer", (2.9, 10.0, 3.8), 0.15),
    ("vehicle.motorcycle", "motorcycle", (0.77, 2.11, 1.47), 0.08),
    ("vehicle.bicycle", "bicycle", (0.6, 1.7, 1.28), 0.06),
    ("human.pedestrian.adult", "pedestrian", (0.67, 0.73, 1.77), 0.08),
    ("human.pedestrian.child", "pedestrian", (0.52, 0.5, 1.32), 0.1),
    ("movable_object.barrier", "barrier", (2.53, 0.5, 0.98), 0.05),
    ("movable_object.trafficcone", "traffic_cone", (0.41, 0.41, 1.07), 0.08),
    ("static_object.bicycle_rack", None, (2.2, 4.0, 1.2), 0.0),
)
CAT = {name: i for i, (name, *_rest) in enumerate(CATEGORIES)}

#: nuScenes attribute names; ``attribute`` arrays hold an index here or -1 (no attribute).
ATTRIBUTES: tuple[str, ...] = (
    "vehicle.moving",
    "vehicle.stopped",
    "vehicle.parked",
    "cycle.with_rider",
    "cycle.without_rider",
    "pedestrian.moving",
    "pedestrian.standing",
    "pedestrian.sitting_lying_down",
)
ATTR = {name: i for i, name in enumerate(ATTRIBUTES)}

KEY_DT = 0.5  # s between key frames (2 Hz)
SUBSTEPS = 5  # integration steps per key-frame interval (0.1 s)
ANNOTATION_RANGE = 80.0  # m
LANES = (-5.25, -1.75, 1.75, 5.25)  # lane centres; y < 0 drives along +x
BIKE_LANE = 7.0
PARKING = 8.6
SIDEWALK = (10.5, 13.0)
RACK_Y = 13.7
HEADWAY = 1.2  # s, car following
MIN_GAP = 2.0  # m, bumper to bumper at standstill

# Agent kinds (how the attribute of a frame is chosen).
KIND_VEHICLE, KIND_CYCLE, KIND_PED, KIND_PARKED, KIND_PARKED_CYCLE, KIND_STATIC = range(6)
KIND_EGO = -1


@dataclass(frozen=True)
class WorldTruth:
    """Dense ground truth of all scenes: N objects × T key frames (global frame).

    ``ego_xy`` (S, T, 2), ``ego_yaw`` (S, T); per object ``scene`` (N,), ``category`` (N,) index
    into :data:`CATEGORIES`, ``size`` (N, 3) w, l, h; per object and frame ``xy`` (N, T, 2),
    ``z`` (N,), ``yaw`` (N, T), ``velocity`` (N, T, 2), ``present`` (N, T) annotated,
    ``occlusion`` (N, T) level 0-3, ``lidar_pts`` / ``radar_pts`` (N, T), ``attribute`` (N, T)
    index into :data:`ATTRIBUTES` or -1. ``rack`` (N,) is True for bicycles parked in a rack.
    """

    n_scenes: int
    n_samples: int
    ego_xy: np.ndarray
    ego_yaw: np.ndarray
    scene: np.ndarray
    category: np.ndarray
    size: np.ndarray
    xy: np.ndarray
    z: np.ndarray
    yaw: np.ndarray
    velocity: np.ndarray
    present: np.ndarray
    occlusion: np.ndarray
    lidar_pts: np.ndarray
    radar_pts: np.ndarray
    attribute: np.ndarray
    rack: np.ndarray

    def range_to_ego(self) -> np.ndarray:
        """(N, T) BEV distance of each object from its scene's ego position (m)."""
        return np.linalg.norm(self.xy - self.ego_xy[self.scene], axis=2)
