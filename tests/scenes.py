"""Small hand-made scenes shared by the pipeline and offline tests."""

from __future__ import annotations

import numpy as np

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID
from easypoly.pipeline.scene import SceneInput


def make_scene(
    name: str,
    seed: int,
    frames: int = 12,
    objects: int = 6,
    *,
    seen: float = 0.85,
    noise: float = 0.1,
    max_clutter: int = 3,
    uneven: bool = False,
) -> SceneInput:
    """Cars and pedestrians moving straight, with position ``noise`` (m), each seen with
    probability ``seen`` per frame, and 0..``max_clutter`` clutter cars per frame; frames 0.5 s
    apart, or 0.4-0.6 s apart with ``uneven``."""
    rng = np.random.default_rng(seed)
    labels = rng.choice([CLASS_ID["car"], CLASS_ID["pedestrian"]], objects)
    start = rng.uniform(-30.0, 30.0, (objects, 2))
    vel = rng.normal(0.0, 2.0, (objects, 2))
    size = np.where(labels[:, None] == CLASS_ID["car"], [1.9, 4.6, 1.7], [0.7, 0.7, 1.8])
    if uneven:
        times = 100.0 * seed + np.cumsum(rng.uniform(0.4, 0.6, frames))
    else:
        times = 0.5 * np.arange(frames) + 100.0 * seed
    out = []
    for t in times:
        visible = rng.random(objects) < seen
        n, clutter = int(visible.sum()), int(rng.integers(0, max_clutter + 1))
        centre = start + vel * (t - times[0]) + rng.normal(0, noise, (objects, 2))
        out.append(
            Boxes.from_arrays(
                center=np.c_[np.r_[centre[visible], rng.uniform(-40, 40, (clutter, 2))],
                             np.ones(n + clutter)],
                size=np.r_[size[visible], np.tile([1.9, 4.6, 1.7], (clutter, 1))],
                yaw=np.r_[np.arctan2(vel[visible, 1], vel[visible, 0]),
                          rng.uniform(-3, 3, clutter)],
                velocity=np.r_[vel[visible], np.zeros((clutter, 2))],
                score=np.r_[rng.uniform(0.4, 0.95, n), rng.uniform(0.2, 0.5, clutter)],
                label=np.r_[labels[visible], np.full(clutter, CLASS_ID["car"])],
            )
        )  # fmt: skip
    tokens = tuple(f"{name}-{k:03d}" for k in range(frames))
    return SceneInput(name, tokens, times, tuple(out))
