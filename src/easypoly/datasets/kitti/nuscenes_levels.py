"""The hard and model detection levels: perturbed clean boxes and the simulated detector."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from easypoly.boxes import wrap_angle
from easypoly.datasets.kitti.ego_motion import to_world
from easypoly.datasets.kitti.nuscenes_detections import detection_arrays, ego_range, take_detections
from easypoly.sim.detector import DETECTION_NAMES, SimDetections
from easypoly.sim.truth import CATEGORIES, WorldTruth

#: Half the horizontal field of view of the KITTI colour camera (621 px of f = 721.5 px).
CAMERA_HALF_FOV = float(np.arctan2(621.0, 721.5))
CAMERA_HEIGHT = 1.65  # m, camera above the road: the road is at z = -1.65


@dataclass(frozen=True)
class HardClassParams:
    """Perturbation of one detection class for the ``hard`` level (defaults: shared values).

    Sigmas and the miss rate ``(a, b)`` are ``a + b * range / 50 m``; rates are per box or per
    key frame; logits are those of the scores (``score = sigmoid(logit)``).
    """

    miss: tuple[float, float]  # P(a detected true box is dropped)
    sigma_along: tuple[float, float]  # m, centre noise along the box heading
    sigma_across: tuple[float, float]  # m, centre noise across it
    size_log_sigma: float  # sd of the log-size noise, each of w, l, h
    yaw_sigma: float  # rad
    dup_offset: float  # m, rms BEV offset of a near-duplicate from its box
    clutter_per_sample: float  # mean ghosts per key frame (Poisson births, geometric lives)
    clutter_near: float  # share of ghosts born 1-4 m from a true object (else anywhere in view)
    miss_persistence: float = 0.6  # P(dropped | dropped at the previous key frame): runs
    dup_rate: float = 0.12  # P(a kept true box gets a near-duplicate)
    dup_logit_drop: tuple[float, float] = (2.0, 0.7)  # mean, sd: duplicate below its box
    clutter_persistence: float = 0.6  # P(a ghost lives on to the next key frame)
    clutter_logit: tuple[float, float] = (-1.0, 1.0)  # mean, sd per ghost (+ 0.3 per frame)


@dataclass(frozen=True)
class HardParams:
    """The ``hard`` level: per-class :class:`HardClassParams` and the score noise of all boxes."""

    classes: dict[str, HardClassParams]
    score_logit_sd: float  # sd of the logit noise added to every kept clean box


#: Calibrated on the train split only, at 2 Hz (rates are per key frame, so 10 Hz is harsher):
#: ``fastpoly``'s AMOTA on ``hard`` is 0.102 below ``clean`` on average over seeds 0-15 (sd
#: 0.036; seed 0: 0.071), the gap between easy and hard detections of the benchmark it mimics.
HARD = HardParams(
    classes={
        "car": HardClassParams(
            miss=(0.08, 0.12),
            sigma_along=(0.20, 0.50),
            sigma_across=(0.12, 0.22),
            size_log_sigma=0.06,
            yaw_sigma=0.08,
            dup_offset=0.6,
            clutter_per_sample=3.0,
            clutter_near=0.4,
        ),
        "pedestrian": HardClassParams(
            miss=(0.09, 0.12),
            sigma_along=(0.12, 0.22),
            sigma_across=(0.12, 0.22),
            size_log_sigma=0.08,
            yaw_sigma=0.3,
            dup_offset=0.4,
            clutter_per_sample=2.0,
            clutter_near=0.5,
        ),
        "bicycle": HardClassParams(
            miss=(0.09, 0.12),
            sigma_along=(0.18, 0.38),
            sigma_across=(0.12, 0.22),
            size_log_sigma=0.08,
            yaw_sigma=0.15,
            dup_offset=0.5,
            clutter_per_sample=0.6,
            clutter_near=0.5,
        ),
    },
    score_logit_sd=1.0,
)


def _persistent_misses(
    rng: np.random.Generator, rate: np.ndarray, persistence: np.ndarray, valid: np.ndarray
) -> np.ndarray:
    """(N, T) misses with marginal ``rate`` (N, T) that come in runs, where ``valid`` (N, T).

    A two-state chain along T, restarted after each invalid frame: P(miss | missed before) is
    ``q = max(persistence, rate)`` (N,), P(miss | hit before) ``rate (1 - q) / (1 - rate)``.
    """
    u = rng.random(rate.shape)
    miss = np.zeros(rate.shape, dtype=bool)
    for j in range(rate.shape[1]):
        m = rate[:, j]
        q = np.maximum(persistence, m)
        p = m.copy()
        if j:
            after_hit = np.where(m < 1.0, m * (1.0 - q) / np.maximum(1.0 - m, 1e-12), 1.0)
            p = np.where(valid[:, j - 1], np.where(miss[:, j - 1], q, after_hit), m)
        miss[:, j] = valid[:, j] & (u[:, j] < p)
    return miss


def _clutter(
    rng: np.random.Generator,
    truth: WorldTruth,
    samples: np.ndarray,
    label: int,
    params: HardClassParams,
) -> dict[str, np.ndarray]:
    """Ghost boxes of one class: births per key frame, geometric lifetimes, static positions.

    A share :attr:`~HardClassParams.clutter_near` is born 1-4 m from a true object of any class
    present at the birth frame, the rest uniformly over the area of the camera's field of view
    between 2 and 50 m. Returns per-box arrays (sample, center, size, yaw, logit).
    """
    S, T = truth.n_scenes, truth.n_samples
    lam, live = params.clutter_per_sample, params.clutter_persistence
    rate = np.full((S, T), lam * (1.0 - live))
    rate[:, 0] = lam
    rate[np.arange(T)[None] >= samples[:, None]] = 0.0
    births = rng.poisson(rate)
    scene, start = np.nonzero(births)
    scene, start = np.repeat(scene, births[scene, start]), np.repeat(start, births[scene, start])
    k = len(scene)
    length = rng.geometric(1.0 - live, k) if live > 0 else np.ones(k, dtype=np.int64)
    end = np.minimum(start + length, samples[scene])
    r = np.sqrt(rng.uniform(2.0**2, 50.0**2, k))
    az = rng.uniform(-CAMERA_HALF_FOV, CAMERA_HALF_FOV, k)
    ego = np.concatenate([truth.ego_xy, truth.ego_yaw[..., None]], axis=-1)[scene, start]
    xy, _ = to_world(ego, np.stack([r * np.cos(az), r * np.sin(az)], axis=1), np.zeros(k))
    near = rng.random(k) < params.clutter_near
    for i in np.flatnonzero(near):
        objs = np.flatnonzero((truth.scene == scene[i]) & truth.present[:, start[i]])
        if len(objs):
            anchor = truth.xy[objs[rng.integers(len(objs))], start[i]]
            d, a = rng.uniform(1.0, 4.0), rng.uniform(-np.pi, np.pi)
            xy[i] = anchor + d * np.array([np.cos(a), np.sin(a)])
    category = next(i for i, c in enumerate(CATEGORIES) if c[1] == DETECTION_NAMES[label])
    size = np.array(CATEGORIES[category][2]) * np.exp(rng.normal(0.0, 0.15, (k, 3)))
    yaw = rng.uniform(-np.pi, np.pi, k)
    base = rng.normal(*params.clutter_logit, k)
    ghost = np.repeat(np.arange(k), end - start)
    frame = np.arange(len(ghost)) - np.repeat(np.cumsum(end - start) - (end - start), end - start)
    frame += start[ghost]
    m = len(ghost)
    center = np.concatenate(
        [
            xy[ghost] + rng.normal(0.0, 0.15, (m, 2)),
            (size[ghost, 2] / 2 - CAMERA_HEIGHT + rng.normal(0.0, 0.1, m))[:, None],
        ],
        axis=1,
    )
    return {
        "sample": scene[ghost] * T + frame,
        "center": center,
        "size": size[ghost],
        "yaw": yaw[ghost] + rng.normal(0.0, 0.05, m),
        "logit": base[ghost] + rng.normal(0.0, 0.3, m),
    }


def perturb_detections(
    clean: SimDetections,
    truth: WorldTruth,
    samples: np.ndarray,
    params: HardParams = HARD,
    seed: int = 0,
) -> SimDetections:
    """The ``hard`` level: ``clean`` (with ``truth`` matches) perturbed by ``params``.

    Misses drop true boxes (``clean.truth >= 0``) in runs per object; every kept box gets
    localisation noise in its own frame and logit noise; kept true boxes may get a duplicate;
    clutter is added per class. ``samples`` (S,) key frames per scene. Deterministic in ``seed``.
    Output ``truth`` is the object of a true box or duplicate, -1 for a false box.
    """
    rng = np.random.default_rng([seed, 7])
    N, T = truth.present.shape
    class_names = list(params.classes)
    lookup = np.full(len(DETECTION_NAMES), -1)
    lookup[[DETECTION_NAMES.index(n) for n in class_names]] = np.arange(len(class_names))
    box_class = lookup[clean.label]
    if (box_class < 0).any():
        raise ValueError(f"perturb_detections: params cover only {', '.join(class_names)}")

    def per_box(field: str) -> np.ndarray:
        """(M, ...) the ``field`` of each box's class parameters."""
        return np.array([getattr(params.classes[n], field) for n in class_names])[box_class]

    rng_50 = ego_range(clean, truth) / 50.0
    is_true = clean.truth >= 0
    obj, frame = clean.truth[is_true], clean.sample[is_true] % T
    miss_ab, persist = per_box("miss"), per_box("miss_persistence")
    rate = np.zeros((N, T))
    rate[obj, frame] = np.clip(miss_ab[is_true, 0] + miss_ab[is_true, 1] * rng_50[is_true], 0, 1)
    q = np.zeros(N)
    q[obj] = persist[is_true]
    valid = np.zeros((N, T), dtype=bool)
    valid[obj, frame] = True
    missed = _persistent_misses(rng, rate, q, valid)
    keep = ~is_true
    keep[is_true] = ~missed[obj, frame]

    k = int(keep.sum())
    along, across = per_box("sigma_along")[keep], per_box("sigma_across")[keep]
    r50 = rng_50[keep]
    e_along = (along[:, 0] + along[:, 1] * r50) * rng.standard_normal(k)
    e_across = (across[:, 0] + across[:, 1] * r50) * rng.standard_normal(k)
    yaw = clean.yaw[keep]
    c, s = np.cos(yaw), np.sin(yaw)
    center = clean.center[keep].copy()
    center[:, 0] += c * e_along - s * e_across
    center[:, 1] += s * e_along + c * e_across
    size_sd = per_box("size_log_sigma")[keep]
    size = clean.size[keep] * np.exp(size_sd[:, None] * rng.standard_normal((k, 3)))
    yaw = yaw + per_box("yaw_sigma")[keep] * rng.standard_normal(k)
    logit = clean.logit[keep] + params.score_logit_sd * rng.standard_normal(k)
    label, owner = clean.label[keep], clean.truth[keep]

    dup = (owner >= 0) & (rng.random(k) < per_box("dup_rate")[keep])
    nd = int(dup.sum())
    offset = per_box("dup_offset")[keep][dup] / np.sqrt(2.0)
    drop = per_box("dup_logit_drop")[keep][dup]
    dup_center = center[dup].copy()
    dup_center[:, :2] += offset[:, None] * rng.standard_normal((nd, 2))
    parts = [
        (clean.sample[keep], center, size, yaw, logit, label, owner, np.zeros(k, bool)),
        (
            clean.sample[keep][dup],
            dup_center,
            size[dup] * np.exp(rng.normal(0.0, 0.05, (nd, 3))),
            yaw[dup] + rng.normal(0.0, 0.1, nd),
            logit[dup] - (drop[:, 0] + drop[:, 1] * rng.standard_normal(nd)),
            label[dup],
            owner[dup],
            np.ones(nd, bool),
        ),
    ]
    for name, p in params.classes.items():
        ghosts = _clutter(rng, truth, samples, DETECTION_NAMES.index(name), p)
        m = len(ghosts["sample"])
        parts.append(
            (
                *(ghosts[key] for key in ("sample", "center", "size", "yaw", "logit")),
                np.full(m, DETECTION_NAMES.index(name)),
                np.full(m, -1),
                np.zeros(m, bool),
            )
        )
    return detection_arrays(*(np.concatenate(col) for col in zip(*parts, strict=True)))


def model_detections(
    truth: WorldTruth,
    z: np.ndarray,
    samples: np.ndarray,
    seed: int = 0,
    profile: str = "centerpoint",
) -> SimDetections:
    """The ``model`` level: the simulated detector's ``profile`` on the converted ground truth.

    The simulator's world has its road at z = 0 and a 360-degree sensor; here true boxes are
    moved to their per-frame height ``z`` (N, T), clutter down to the road at ``-CAMERA_HEIGHT``,
    and clutter outside the camera's field of view and key frames beyond a scene's ``samples``
    (S,) are dropped (the KITTI labels cover only the camera's view).
    """
    from easypoly.sim.detector import simulate_detections
    from easypoly.sim.profiles import load_profile

    T = truth.n_samples
    dets = simulate_detections(truth, load_profile(profile), seed)
    scene, frame = dets.sample // T, dets.sample % T
    is_true = dets.truth >= 0
    rel = dets.center[:, :2] - truth.ego_xy[scene, frame]
    azimuth = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - truth.ego_yaw[scene, frame])
    keep = (frame < samples[scene]) & (is_true | (np.abs(azimuth) <= CAMERA_HALF_FOV))
    center = dets.center.copy()
    owner = np.maximum(dets.truth, 0)
    center[:, 2] += np.where(is_true, z[owner, frame] - truth.z[owner], -CAMERA_HEIGHT)
    return take_detections(dataclasses.replace(dets, center=center), keep)
