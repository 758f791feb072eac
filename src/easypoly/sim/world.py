"""Ground truth of the synthetic world: an ego vehicle and the traffic around it.

Every scene is a stretch of a main road (four lanes, right-hand traffic, along the scene's +x)
with cross roads every 80-140 m, parking lanes, bike lanes and sidewalks, placed in the global
frame by a random rotation and offset. Agents:

* **path vehicles** (ego, cars, trucks with optional trailers, buses, motorcycles, cyclists) follow
  a lane, may turn into a cross road (a trapezoidal curvature profile: ramp, arc, ramp) and are
  integrated with the kinematic bicycle model about the box centre (slip angle
  ``beta = atan(l_r * kappa)``, yaw rate ``v cos(beta) kappa``); the speed tracks a piecewise
  target (cruise, a change of cruise speed, an optional stop, a curve-speed limit, and a
  car-following limit ``(gap - MIN_GAP) / HEADWAY`` behind the vehicle ahead in the lane, so
  queues form behind stopped vehicles) under acceleration and braking limits; trailers move at
  their tractor's speed; vehicles drawn overlapping an earlier one are left out;
* **pedestrians** walk on sidewalks or across roads, turn, stop, walk in groups, stand, and some
  appear or disappear mid-scene (doors);
* **static objects**: parked vehicles, bike racks with parked bicycles inside, barriers, traffic
  cones.

Occlusion levels (0 visible, 1 partly, 2 mostly, 3 hidden: no lidar or radar points) are the
larger of a random part (a per-object Markov chain of partial levels plus random full-occlusion
intervals) and a geometric part: the shadow of nearer vehicles seen from the lidar
(:mod:`.occlusion`). Lidar points fall with range (Poisson, mean proportional to the box's
side area over range², scaled by visibility).
Objects are annotated at the key frames where they exist and lie within ``ANNOTATION_RANGE`` of
the ego vehicle, so they enter and leave range. Units: metres, radians, seconds, m/s.
"""

from __future__ import annotations

import numpy as np

from easypoly.sim.agents import PED_COLS, STATIC_COLS, Agents
from easypoly.sim.motion import simulate_paths, simulate_peds
from easypoly.sim.occlusion import shadow_levels
from easypoly.sim.scene import scene_agents
from easypoly.sim.truth import (
    ANNOTATION_RANGE,
    ATTR,
    CAT,
    CATEGORIES,
    KEY_DT,
    KIND_CYCLE,
    KIND_EGO,
    KIND_PARKED,
    KIND_PARKED_CYCLE,
    KIND_PED,
    KIND_VEHICLE,
    WorldTruth,
)


def generate_truth(n_scenes: int, n_samples: int, seed: int, density: float = 1.0) -> WorldTruth:
    """Draw the ground truth of ``n_scenes`` scenes of ``n_samples`` key frames (2 Hz)."""
    rng = np.random.default_rng([seed, 1])
    duration = (n_samples - 1) * KEY_DT
    vehicles, peds, static = Agents(), Agents(PED_COLS), Agents(STATIC_COLS)
    for scene in range(n_scenes):
        scene_agents(rng, scene, duration, density, vehicles, peds, static)
    va, pa, sa = vehicles.arrays(), peds.arrays(), static.arrays()
    T = n_samples
    vp = simulate_paths(va, T)
    pp = simulate_peds(pa, T)
    key_t = np.arange(T) * KEY_DT

    # The ego vehicle is the first path agent of each scene.
    ego = np.flatnonzero(va["kind"] == KIND_EGO)
    ego_scene = va["scene"][ego]
    ego_xy = np.zeros((n_scenes, T, 2))
    ego_yaw = np.zeros((n_scenes, T))
    ego_xy[ego_scene] = np.stack([vp["x"][ego], vp["y"][ego]], axis=2)
    ego_yaw[ego_scene] = vp["yaw"][ego]
    keep = (va["kind"] != KIND_EGO) & vp["valid"]

    n_s = len(sa["cat"])
    zeros = np.zeros((n_s, T))
    parts = {
        "scene": [va["scene"][keep], pa["scene"], sa["scene"]],
        "cat": [va["cat"][keep], pa["cat"], sa["cat"]],
        "size": [va["size"][keep], pa["size"], sa["size"]],
        "x": [vp["x"][keep], pp["x"], np.repeat(sa["xy"][:, :1], T, axis=1)],
        "y": [vp["y"][keep], pp["y"], np.repeat(sa["xy"][:, 1:], T, axis=1)],
        "yaw": [vp["yaw"][keep], pp["yaw"], np.repeat(sa["yaw"][:, None], T, axis=1)],
        "vx": [vp["vx"][keep], pp["vx"], zeros],
        "vy": [vp["vy"][keep], pp["vy"], zeros],
        "speed": [vp["speed"][keep], pp["speed"], zeros],
        "kind": [va["kind"][keep], np.full(len(pa["cat"]), KIND_PED), sa["kind"]],
        "exists": [
            np.ones((int(keep.sum()), T), bool),
            (key_t[None] >= pa["birth"][:, None]) & (key_t[None] <= pa["death"][:, None]),
            np.ones((n_s, T), bool),
        ],
        "rack": [np.zeros(int(keep.sum()), bool), np.zeros(len(pa["cat"]), bool), sa["rack"]],
    }
    w = {k: np.concatenate(v) for k, v in parts.items()}
    n = len(w["cat"])

    # Scene frame -> global frame: rotation theta and offset per scene.
    theta = rng.uniform(-np.pi, np.pi, n_scenes)
    offset = np.stack(
        [300.0 + 2500.0 * (np.arange(n_scenes) % 20), 300.0 + 2500.0 * (np.arange(n_scenes) // 20)],
        axis=1,
    )

    def to_global(x: np.ndarray, y: np.ndarray, sc: np.ndarray) -> np.ndarray:
        c, s_ = np.cos(theta[sc])[:, None], np.sin(theta[sc])[:, None]
        return np.stack([c * x - s_ * y, s_ * x + c * y], axis=2)

    sc = w["scene"]
    xy = to_global(w["x"], w["y"], sc) + offset[sc][:, None, :]
    vel = to_global(w["vx"], w["vy"], sc)
    yaw = (w["yaw"] + theta[sc][:, None] + np.pi) % (2 * np.pi) - np.pi
    all_sc = np.arange(n_scenes)
    ego_g = to_global(ego_xy[..., 0], ego_xy[..., 1], all_sc) + offset[:, None, :]
    ego_yaw_g = (ego_yaw + theta[:, None] + np.pi) % (2 * np.pi) - np.pi

    dist = np.linalg.norm(xy - ego_g[sc], axis=2)
    present = w["exists"] & (dist <= ANNOTATION_RANGE)

    # Occlusion: partial levels (Markov chain) and full-occlusion intervals.
    static_like = np.isin(w["kind"], [KIND_PARKED, KIND_PARKED_CYCLE])
    occ = np.zeros((n, T), dtype=np.int8)
    init = np.where(static_like[:, None], [[0.5, 0.3, 0.2]], [[0.75, 0.18, 0.07]])
    occ[:, 0] = (rng.random((n, 1)) > np.cumsum(init, axis=1)).sum(axis=1)
    for j in range(1, T):
        change = rng.random(n) < 0.15
        redraw = (rng.random((n, 1)) > np.cumsum(init, axis=1)).sum(axis=1)
        occ[:, j] = np.where(change, redraw, occ[:, j - 1])
    rate = np.where(static_like, 0.5, 0.35) * (T / 40.0)
    k_max = 4
    count = np.minimum(rng.poisson(rate), k_max)
    start = rng.integers(0, T, (n, k_max))
    length = 1 + rng.geometric(0.35, (n, k_max))
    j = np.arange(T)[None, None, :]
    full = (j >= start[..., None]) & (j < (start + length)[..., None])
    full &= (np.arange(k_max)[None, :] < count[:, None])[..., None]
    full = full.any(axis=1) & ~w["rack"][:, None]
    occ[full] = 3
    cat = w["cat"]
    occ = np.maximum(occ, shadow_levels(xy, yaw, ego_g, sc, w["size"], present, cat, n_scenes))
    occ[w["rack"] | (cat == CAT["static_object.bicycle_rack"])] = 0

    size = w["size"]
    visible = np.array([1.0, 0.6, 0.3, 0.0])[occ]
    side_area = (size[:, 1] + size[:, 0]) * size[:, 2]
    mean_pts = 2000.0 * side_area[:, None] * visible / np.maximum(dist, 3.0) ** 2
    lidar = rng.poisson(mean_pts)
    vehicle_like = np.array([c[0].startswith("vehicle.") for c in CATEGORIES])[cat]
    radar = np.where(
        vehicle_like[:, None] & (dist < 70.0) & (occ < 3), rng.poisson(2.0 * visible), 0
    )
    lidar = np.where(present, lidar, 0)
    radar = np.where(present, radar, 0)

    # Attributes per frame.
    kind = w["kind"][:, None]
    moving = w["speed"] > 0.5
    attr = np.full((n, T), -1, dtype=np.int8)
    attr = np.where(
        kind == KIND_VEHICLE,
        np.where(moving, ATTR["vehicle.moving"], ATTR["vehicle.stopped"]),
        attr,
    )
    attr = np.where(kind == KIND_CYCLE, ATTR["cycle.with_rider"], attr)
    attr = np.where(kind == KIND_PARKED, ATTR["vehicle.parked"], attr)
    attr = np.where(kind == KIND_PARKED_CYCLE, ATTR["cycle.without_rider"], attr)
    is_ped = np.array([c[1] == "pedestrian" for c in CATEGORIES])[cat][:, None]
    attr = np.where(
        is_ped,
        np.where(w["speed"] > 0.3, ATTR["pedestrian.moving"], ATTR["pedestrian.standing"]),
        attr,
    )

    return WorldTruth(
        n_scenes=n_scenes,
        n_samples=T,
        ego_xy=ego_g,
        ego_yaw=ego_yaw_g,
        scene=sc.astype(np.int64),
        category=cat.astype(np.int64),
        size=size,
        xy=xy,
        z=size[:, 2] / 2,
        yaw=yaw,
        velocity=vel,
        present=present,
        occlusion=occ,
        lidar_pts=lidar.astype(np.int64),
        radar_pts=radar.astype(np.int64),
        attribute=attr.astype(np.int8),
        rack=w["rack"].astype(bool),
    )
