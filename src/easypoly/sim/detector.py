"""Simulated 3D detector: turns a :class:`~easypoly.sim.truth.WorldTruth` into boxes.

Per detection class (the nuScenes detection classes of the world's categories) the profile
(:mod:`easypoly.sim.profiles`) gives:

* recall as a table over range, times a factor per partial-occlusion level; boxes without lidar
  points are never detected. Misses persist: a two-state Markov chain per object with
  P(miss | missed at the previous key frame) = ``miss_persistence`` (at least the marginal miss
  rate) and the complementary P(miss | hit) that keeps the marginal rate;
* errors in the object's frame (along / across the heading, vertical), log size errors with a
  bias, yaw errors, each with a sigma table over range and AR(1) correlation ``error_autocorr``
  between key frames; 180° yaw flips; velocity noise;
* scores: ``logit = a + b·range + sd·z``, ``z = sqrt(share)·track + sqrt(1 - share)·frame``
  (standard normal) for true positives, a separate normal for clutter; the emitted score is
  ``sigmoid(logit)``. Better-scored boxes are better localised: the BEV position, yaw and size
  errors are scaled by ``exp(c·z) / g(c)`` with ``c`` from ``score_error_slope`` and ``g(c)`` the
  robust sigma of that scale mixture, so the tables stay the robust sigma of all errors; logits
  below ``score_logit_min`` (the detector's output threshold) are reflected above it, since the
  profile's recall and clutter rates are those of emitted boxes;
* near-duplicate boxes of true positives (offset, lower score), label confusion between
  look-alike classes (``confusion``), and clutter: ghosts per frame (Poisson; a share
  ``fp_near_object`` 1-4 m from a true object of any class, the rest by the range histogram
  around the ego vehicle) that survive to the next key frame with probability ``fp_persistence``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from easypoly.datasets.nuscenes.submission import MAX_BOXES_PER_SAMPLE
from easypoly.sim.profiles import Profile, table
from easypoly.sim.truth import ATTR, CATEGORIES, WorldTruth

#: Detection classes the simulator emits (nuScenes detection names).
DETECTION_NAMES: tuple[str, ...] = (
    "car",
    "truck",
    "bus",
    "trailer",
    "motorcycle",
    "bicycle",
    "pedestrian",
    "barrier",
    "traffic_cone",
)
_DET = {name: i for i, name in enumerate(DETECTION_NAMES)}
_FP_ATTRIBUTE = {
    "car": ATTR["vehicle.parked"],
    "truck": ATTR["vehicle.parked"],
    "bus": ATTR["vehicle.stopped"],
    "trailer": ATTR["vehicle.parked"],
    "motorcycle": ATTR["cycle.without_rider"],
    "bicycle": ATTR["cycle.without_rider"],
    "pedestrian": ATTR["pedestrian.standing"],
    "barrier": -1,
    "traffic_cone": -1,
}
_MEAN_SIZE = {
    name: np.array(next(c[2] for c in CATEGORIES if c[1] == name)) for name in DETECTION_NAMES
}
NEAR_OBJECT = 4.0  # m: clutter "near an object" lies 1-4 m from a true box centre


@dataclass(frozen=True)
class SimDetections:
    """Flat arrays of M simulated boxes (global frame).

    ``sample`` (M,) = scene · T + key frame; ``center`` (M, 3); ``size`` (M, 3) w, l, h;
    ``yaw`` (M,); ``velocity`` (M, 2); ``logit`` (M,) and ``score`` = sigmoid(logit);
    ``label`` (M,) index into :data:`DETECTION_NAMES`; ``attribute`` (M,) index into
    :data:`~easypoly.sim.truth.ATTRIBUTES` or -1; ``truth`` (M,) object index of a true
    positive or duplicate, -1 for clutter; ``duplicate`` (M,) bool.
    """

    sample: np.ndarray
    center: np.ndarray
    size: np.ndarray
    yaw: np.ndarray
    velocity: np.ndarray
    logit: np.ndarray
    score: np.ndarray
    label: np.ndarray
    attribute: np.ndarray
    truth: np.ndarray
    duplicate: np.ndarray


def _object_params(
    world: WorldTruth, profile: Profile, det_idx: np.ndarray, rng_m: np.ndarray
) -> dict[str, np.ndarray]:
    """Per-object (N,) or per-object-frame (N, T) parameter arrays from the class profiles."""
    n, t = world.present.shape
    out = {
        k: np.zeros((n, t))
        for k in ("recall", "s_long", "s_lat", "s_z", "s_size", "s_yaw", "s_vel")
    }
    for k in (
        "q",
        "rho",
        "flip",
        "tp_a",
        "tp_b",
        "tp_sd",
        "share",
        "dup",
        "dup_off",
        "drop_mu",
        "drop_sd",
        "c_pos",
        "c_yaw",
        "c_size",
    ):
        out[k] = np.zeros(n)
    out["occ_factor"] = np.zeros((n, 4))
    out["bias"] = np.zeros((n, 3))
    for name, d in _DET.items():
        sel = det_idx == d
        if not sel.any():
            continue
        p = profile.params(name)
        r = rng_m[sel]
        for key, spec in (
            ("recall", "recall"),
            ("s_long", "pos_sigma_long"),
            ("s_lat", "pos_sigma_lat"),
            ("s_z", "pos_sigma_z"),
            ("s_size", "size_log_sigma"),
            ("s_yaw", "yaw_sigma"),
            ("s_vel", "velocity_sigma"),
        ):
            out[key][sel] = table(p[spec], r)
        out["occ_factor"][sel] = list(p["recall_occlusion_factor"][:3]) + [0.0]
        out["bias"][sel] = p["size_log_bias"]
        out["q"][sel] = p["miss_persistence"]
        out["rho"][sel] = p["error_autocorr"]
        out["flip"][sel] = p["yaw_flip_rate"]
        out["tp_a"][sel], out["tp_b"][sel], out["tp_sd"][sel] = p["tp_logit"]
        out["share"][sel] = p["tp_logit_track_share"]
        out["dup"][sel] = p["dup_rate"]
        out["dup_off"][sel] = p["dup_offset_sigma"]
        out["drop_mu"][sel], out["drop_sd"][sel] = p["dup_logit_drop"]
        for key, part in (("c_pos", "position"), ("c_yaw", "yaw"), ("c_size", "size")):
            out[key][sel] = p["score_error_slope"][part]
    return out


@cache
def mixture_sigma(c: float) -> float:
    """Robust sigma (1.4826 · median absolute value) of ``N(0,1) · exp(c·Z)``, Z ~ N(0,1)."""
    from scipy.optimize import brentq
    from scipy.special import ndtr

    if c == 0.0:
        return 1.0
    z, w = np.polynomial.hermite_e.hermegauss(80)
    w = w / w.sum()
    half = lambda m: float(np.sum(w * (2.0 * ndtr(m * np.exp(-c * z)) - 1.0))) - 0.5  # noqa: E731
    return 1.4826 * brentq(half, 1e-6, 100.0, xtol=1e-12)


def _quality_scale(c: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Error scale ``exp(c·z) / mixture_sigma(c)`` per box, (M,) from per-box slopes ``c``."""
    norm = np.ones(len(c))
    for value in np.unique(c):
        norm[c == value] = mixture_sigma(float(value))
    return np.exp(c * z) / norm


def _ar1(rng: np.random.Generator, rho: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Unit-variance AR(1) noise (N, T, K) with per-object lag-1 correlation ``rho`` (N,)."""
    noise = rng.standard_normal(shape)
    out = np.empty(shape)
    out[:, 0] = noise[:, 0]
    a, b = rho[:, None], np.sqrt(1.0 - rho**2)[:, None]
    for j in range(1, shape[1]):
        out[:, j] = a * out[:, j - 1] + b * noise[:, j]
    return out


def _pick_label(rng: np.random.Generator, profile: Profile, label: np.ndarray) -> np.ndarray:
    """Swap labels of look-alike classes with the profile's confusion probabilities."""
    out = label.copy()
    u = rng.random(len(label))
    for name, table_ in profile.confusion.items():
        sel = label == _DET[name]
        edge = 0.0
        for other, prob in table_.items():
            hit = sel & (u >= edge) & (u < edge + prob)
            out[hit] = _DET[other]
            edge += prob
    return out


def _clutter(world: WorldTruth, profile: Profile, rng: np.random.Generator) -> dict:
    """Clutter ghosts per scene and class, persisting between key frames."""
    S, T = world.n_scenes, world.n_samples
    # Per key frame, the objects present in each scene (scene-sorted) for near-object clutter.
    by_frame = []
    for j in range(T):
        objs = np.flatnonzero(world.present[:, j])
        objs = objs[np.argsort(world.scene[objs], kind="stable")]
        counts = np.bincount(world.scene[objs], minlength=S)
        by_frame.append((objs, counts, np.cumsum(counts) - counts))
    cols: dict[str, list[np.ndarray]] = {
        k: [] for k in ("sample", "xy", "z", "size", "yaw", "vel", "logit", "label")
    }
    for name, d in _DET.items():
        p = profile.params(name)
        lam, persist = p["fp_per_frame"], p["fp_persistence"]
        if lam <= 0:
            continue
        edges = np.asarray(p["fp_range_hist"]["edges_m"], dtype=float)
        weight = np.asarray(p["fp_range_hist"]["weight"], dtype=float)
        weight = weight / weight.sum()
        mu, sd = p["fp_logit"]
        mean_size = _MEAN_SIZE[name]
        alive = {
            "scene": np.zeros(0, np.int64),
            "rel": np.zeros((0, 2)),
            "size": np.zeros((0, 3)),
            "yaw": np.zeros(0),
            "base": np.zeros(0),
        }
        for j in range(T):
            keep = rng.random(len(alive["scene"])) < persist
            alive = {k: v[keep] for k, v in alive.items()}
            births = rng.poisson(lam * (1.0 if j == 0 else 1.0 - persist), S)
            k = int(births.sum())
            b = rng.choice(len(weight), k, p=weight)
            r = rng.uniform(edges[b], edges[b + 1])
            az = rng.uniform(-np.pi, np.pi, k)
            scene = np.repeat(np.arange(S), births)
            rel = world.ego_xy[scene, j] + np.stack([r * np.cos(az), r * np.sin(az)], axis=1)
            objs, counts, first = by_frame[j]
            near = (rng.random(k) < p["fp_near_object"]) & (counts[scene] > 0)
            pick = objs[
                first[scene[near]] + (rng.random(near.sum()) * counts[scene[near]]).astype(int)
            ]
            r_near, az_near = (
                rng.uniform(1.0, NEAR_OBJECT, len(pick)),
                rng.uniform(-np.pi, np.pi, len(pick)),
            )
            rel[near] = world.xy[pick, j] + np.stack(
                [r_near * np.cos(az_near), r_near * np.sin(az_near)], axis=1
            )
            new = {
                "scene": scene,
                "rel": rel,
                "size": mean_size * np.exp(rng.normal(0.0, 0.15, (k, 3))),
                "yaw": rng.uniform(-np.pi, np.pi, k),
                "base": rng.normal(mu, sd, k),
            }
            alive = {key: np.concatenate([alive[key], new[key]]) for key in alive}
            m = len(alive["scene"])
            cols["sample"].append(alive["scene"] * T + j)
            cols["xy"].append(alive["rel"] + rng.normal(0.0, 0.2, (m, 2)))
            cols["z"].append(alive["size"][:, 2] / 2 + rng.normal(0.0, 0.15, m))
            cols["size"].append(alive["size"] * np.exp(rng.normal(0.0, 0.05, (m, 3))))
            cols["yaw"].append(alive["yaw"] + rng.normal(0.0, 0.1, m))
            cols["vel"].append(rng.normal(0.0, 0.3, (m, 2)))
            cols["logit"].append(alive["base"] + rng.normal(0.0, 0.3, m))
            cols["label"].append(np.full(m, d))
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in cols.items()}


def simulate_detections(world: WorldTruth, profile: Profile, seed: int) -> SimDetections:
    """Detections of every key frame of ``world`` under ``profile`` (deterministic in ``seed``)."""
    rng = np.random.default_rng([seed, 2])
    n, T = world.present.shape
    det_name = [c[1] for c in CATEGORIES]
    det_idx = np.array([_DET.get(x, -1) if x else -1 for x in det_name])[world.category]
    r = world.range_to_ego()
    p = _object_params(world, profile, det_idx, r)

    # Detection probability and the persistent-miss Markov chain.
    occ = world.occlusion.astype(np.int64)
    prob = p["recall"] * np.take_along_axis(p["occ_factor"], occ, axis=1)
    prob = np.where(world.present & (world.lidar_pts > 0) & (det_idx[:, None] >= 0), prob, 0.0)
    prob = np.clip(prob, 0.0, 1.0)
    detected = np.zeros((n, T), dtype=bool)
    prev_valid = np.zeros(n, dtype=bool)
    prev_miss = np.zeros(n, dtype=bool)
    for j in range(T):
        miss_rate = 1.0 - prob[:, j]
        q = np.maximum(p["q"], miss_rate)
        after_hit = np.divide(
            miss_rate * (1.0 - q), 1.0 - miss_rate, out=np.ones(n), where=miss_rate < 1.0
        )
        p_miss = np.where(
            prev_valid, np.where(prev_miss, q, np.clip(after_hit, 0.0, 1.0)), miss_rate
        )
        miss = rng.random(n) < p_miss
        valid = prob[:, j] > 0
        detected[:, j] = valid & ~miss
        prev_valid, prev_miss = valid, miss & valid

    # Errors: AR(1) over key frames, scaled by the range tables.
    u = _ar1(rng, p["rho"], (n, T, 7))
    track_effect = rng.standard_normal(n)
    obj, frame = np.nonzero(detected)
    flip = rng.random(len(obj)) < p["flip"][obj]
    vel = world.velocity[obj, frame] + p["s_vel"][obj, frame][:, None] * rng.standard_normal(
        (len(obj), 2)
    )
    share = p["share"][obj]
    quality = np.sqrt(share) * track_effect[obj] + np.sqrt(1.0 - share) * rng.standard_normal(
        len(obj)
    )
    logit = p["tp_a"][obj] + p["tp_b"][obj] * r[obj, frame] + p["tp_sd"][obj] * quality
    uu = u[obj, frame]
    k_pos = _quality_scale(p["c_pos"][obj], quality)
    yaw_true = world.yaw[obj, frame]
    c, s = np.cos(yaw_true), np.sin(yaw_true)
    e_long = p["s_long"][obj, frame] * uu[:, 0] * k_pos
    e_lat = p["s_lat"][obj, frame] * uu[:, 1] * k_pos
    xy = world.xy[obj, frame] + np.stack([c * e_long - s * e_lat, s * e_long + c * e_lat], axis=1)
    z = world.z[obj] + p["s_z"][obj, frame] * uu[:, 2]
    k_size = _quality_scale(p["c_size"][obj], quality)[:, None]
    size = world.size[obj] * np.exp(
        p["bias"][obj] + p["s_size"][obj, frame][:, None] * uu[:, 4:7] * k_size
    )
    k_yaw = _quality_scale(p["c_yaw"][obj], quality)
    yaw = yaw_true + p["s_yaw"][obj, frame] * uu[:, 3] * k_yaw + np.pi * flip
    label = _pick_label(rng, profile, det_idx[obj])
    attribute = world.attribute[obj, frame].astype(np.int64)
    sample = world.scene[obj] * T + frame

    # Near-duplicates of true positives.
    dup = rng.random(len(obj)) < p["dup"][obj]
    k = int(dup.sum())
    off = rng.standard_normal((k, 2)) * (p["dup_off"][obj[dup]] / np.sqrt(2.0))[:, None]
    d_logit = logit[dup] - rng.normal(p["drop_mu"][obj[dup]], p["drop_sd"][obj[dup]])
    parts = [
        {
            "sample": sample,
            "xy": xy,
            "z": z,
            "size": size,
            "yaw": yaw,
            "vel": vel,
            "logit": logit,
            "label": label,
            "attribute": attribute,
            "truth": obj,
            "duplicate": np.zeros(len(obj), bool),
        },
        {
            "sample": sample[dup],
            "xy": xy[dup] + off,
            "z": z[dup],
            "size": size[dup] * np.exp(rng.normal(0.0, 0.05, (k, 3))),
            "yaw": yaw[dup] + rng.normal(0.0, 0.1, k),
            "vel": vel[dup] + rng.normal(0, 0.2, (k, 2)),
            "logit": d_logit,
            "label": label[dup],
            "attribute": attribute[dup],
            "truth": obj[dup],
            "duplicate": np.ones(k, bool),
        },
    ]
    clutter = _clutter(world, profile, rng)
    m = len(clutter["sample"])
    fp_attr = np.array([_FP_ATTRIBUTE[x] for x in DETECTION_NAMES])
    parts.append(
        {
            **{key: clutter[key] for key in ("sample", "xy", "z", "size", "yaw", "vel", "logit")},
            "label": clutter["label"].astype(np.int64),
            "attribute": fp_attr[clutter["label"].astype(np.int64)],
            "truth": np.full(m, -1),
            "duplicate": np.zeros(m, bool),
        }
    )
    allp = {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}

    # The profile's rates are of emitted boxes: logits below the output threshold are reflected
    # above it. Then at most MAX_BOXES_PER_SAMPLE per sample (highest scores).
    low = profile.score_logit_min
    allp["logit"] = np.where(allp["logit"] < low, 2 * low - allp["logit"], allp["logit"])
    order = np.lexsort((-allp["logit"], allp["sample"]))
    allp = {key: v[order] for key, v in allp.items()}
    first = np.searchsorted(allp["sample"], allp["sample"], side="left")
    keep = np.arange(len(allp["sample"])) - first < MAX_BOXES_PER_SAMPLE
    allp = {key: v[keep] for key, v in allp.items()}

    return SimDetections(
        sample=allp["sample"].astype(np.int64),
        center=np.concatenate([allp["xy"], allp["z"][:, None]], axis=1),
        size=allp["size"],
        yaw=(allp["yaw"] + np.pi) % (2 * np.pi) - np.pi,
        velocity=allp["vel"],
        logit=allp["logit"],
        score=1.0 / (1.0 + np.exp(-allp["logit"])),
        label=allp["label"].astype(np.int64),
        attribute=allp["attribute"].astype(np.int64),
        truth=allp["truth"].astype(np.int64),
        duplicate=allp["duplicate"].astype(bool),
    )
