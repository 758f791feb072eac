"""Geometric occlusion in the synthetic world: shadows of nearer vehicles seen from the lidar."""

from __future__ import annotations

import numpy as np

from easypoly.sim.truth import CAT, CATEGORIES

LIDAR_HEIGHT = 1.84  # m above ground


def shadow_levels(
    xy: np.ndarray,
    yaw: np.ndarray,
    ego: np.ndarray,
    scene: np.ndarray,
    size: np.ndarray,
    present: np.ndarray,
    cat: np.ndarray,
    n_scenes: int,
) -> np.ndarray:
    """(N, T) occlusion level 0-3 from vehicles standing between the ego's lidar and each object.

    A nearer vehicle hides the share of the target's azimuth span inside its own span (spans from
    the box extent across the line of sight) times the share of the target's height below the
    sight line over the vehicle's opaque part (lidar at ``LIDAR_HEIGHT``; cars are opaque up to
    65 % of their height, the windows let beams through; larger vehicles up to 95 %). The
    largest cover over the vehicles gives the level (> 0.3: 1, > 0.6: 2, > 0.9: 3, fully hidden).
    """
    n, T = present.shape
    names = [c[0] for c in CATEGORIES]
    occluder = np.array(
        [
            x.startswith("vehicle.") and x not in ("vehicle.bicycle", "vehicle.motorcycle")
            for x in names
        ]
    )[cat]
    levels = np.zeros((n, T), dtype=np.int8)
    for j in range(T):
        idx = np.flatnonzero(present[:, j])
        if not len(idx):
            continue
        idx = idx[np.argsort(scene[idx], kind="stable")]
        sc = scene[idx]
        counts = np.bincount(sc, minlength=n_scenes)
        slot = np.arange(len(idx)) - (np.cumsum(counts) - counts)[sc]
        shape = (n_scenes, int(counts.max()))
        rel = xy[idx, j] - ego[sc, j]
        dist = np.maximum(np.linalg.norm(rel, axis=1), 1.0)
        az = np.arctan2(rel[:, 1], rel[:, 0])
        view = yaw[idx, j] - az
        across = size[idx, 1] * np.abs(np.sin(view)) + size[idx, 0] * np.abs(np.cos(view))
        opaque = size[idx, 2] * np.where(cat[idx] == CAT["vehicle.car"], 0.65, 0.95)
        columns = {
            "r": dist,
            "az": az,
            "half": np.arctan(0.5 * across / dist),
            "h": size[idx, 2],
            "opaque": opaque,
            "occ": occluder[idx],
        }
        g = {}
        for key, value in columns.items():
            g[key] = np.full(shape, 1e9 if key == "r" else 0.0)
            g[key][sc, slot] = value
        # Axis 1: target t, axis 2: occluder k.
        d_az = np.abs((g["az"][:, :, None] - g["az"][:, None, :] + np.pi) % (2 * np.pi) - np.pi)
        ht, hk = g["half"][:, :, None], g["half"][:, None, :]
        angular = np.clip(
            (np.minimum(hk + ht - d_az, 2 * np.minimum(hk, ht))) / (2 * ht + 1e-9), 0, 1
        )
        r_t, r_k = g["r"][:, :, None], g["r"][:, None, :]
        sight = LIDAR_HEIGHT - (LIDAR_HEIGHT - g["opaque"][:, None, :]) * r_t / r_k
        vertical = np.clip(sight / (g["h"][:, :, None] + 1e-9), 0.0, 1.0)
        nearer = (r_k < r_t - 1.0) & (g["occ"][:, None, :] > 0)
        cover = np.where(nearer, angular * vertical, 0.0).max(axis=2)
        levels[idx, j] = (cover[sc, slot][:, None] > np.array([0.3, 0.6, 0.9])).sum(axis=1)
    return levels
