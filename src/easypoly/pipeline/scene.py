"""One scene, tracked start to end: the pure unit of work that every executor runs.

``run_scene`` takes only picklable arguments (a config and a :class:`SceneInput`) and returns a
:class:`SceneResult` with *scene-local* track ids ``0, 1, ...``; executors turn them into ids
unique across the whole output with :func:`assign_global_ids` (offset = number of ids issued by
the scenes before, in scene order), so serial and parallel runs give identical ids.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from easypoly.boxes import Boxes
from easypoly.config.schema import TrackerConfig
from easypoly.tracks import TrackBoxes


def as_config(config: TrackerConfig | Mapping[str, Any]) -> TrackerConfig:
    """``config`` itself, or the TrackerConfig its plain-dict form describes."""
    if isinstance(config, TrackerConfig):
        return config
    from easypoly.config import config_from_dict

    return config_from_dict(config, source="<scene config>")


@dataclass(frozen=True, eq=False)
class SceneInput:
    """The detections of one scene in time order.

    ``name``: scene name (used in error messages); ``sample_tokens`` (T,); ``timestamps`` (T,)
    float seconds, strictly increasing; ``frames``: T Boxes, one per sample (possibly empty).
    """

    name: str
    sample_tokens: tuple[str, ...]
    timestamps: np.ndarray
    frames: tuple[Boxes, ...]

    def __post_init__(self) -> None:
        t = len(self.sample_tokens)
        if np.shape(self.timestamps) != (t,) or len(self.frames) != t:
            raise ValueError(
                f"scene {self.name}: {t} sample tokens, {np.shape(self.timestamps)} timestamps "
                f"and {len(self.frames)} frames"
            )


@dataclass(frozen=True, eq=False)
class SceneResult:
    """Tracks of one scene: ``tracks[i]`` belongs to ``sample_tokens[i]``; ids are scene-local.

    ``num_ids`` is the number of ids the scene's tracker issued (local ids are < num_ids).
    """

    name: str
    sample_tokens: tuple[str, ...]
    tracks: tuple[TrackBoxes, ...]
    num_ids: int


def run_scene(config: TrackerConfig | Mapping[str, Any], scene: SceneInput) -> SceneResult:
    """Track one scene with a fresh :class:`easypoly.tracker.Tracker`.

    ``config``: a TrackerConfig, or its plain-dict form (``config.to_dict()``, what executors
    send to workers: plain dicts pickle everywhere). With ``offline.enabled`` the tracks are
    post-processed (:func:`easypoly.offline.postprocess`) once the whole scene is tracked.
    """
    from easypoly.tracker import Tracker

    config = as_config(config)
    tracker = Tracker(config)
    tracks = tuple(
        tracker.step(float(t), frame)
        for t, frame in zip(scene.timestamps.tolist(), scene.frames, strict=True)
    )
    if config.offline.enabled:
        from easypoly.offline import postprocess

        tracks = postprocess(
            tracks, scene.timestamps, config.offline.params(config.classes), scene.frames
        )
    return SceneResult(scene.name, scene.sample_tokens, tracks, tracker.num_ids_issued)


def warm_up_scene(config: TrackerConfig, frames: int = 10) -> SceneInput:
    """A small made-up scene for :func:`warm_up` before any detection is read: per tracked
    class, per frame, a moving box, a near-duplicate of it and a low-score box, so that every
    stage of the tracker runs (0.5 s between frames)."""
    from easypoly.classes import CLASS_ID

    labels = np.repeat([CLASS_ID[c] for c in config.classes], 3)
    n = labels.size
    row = np.arange(n) // 3
    offset = np.tile([0.0, 0.2, 6.0], n // 3)
    score = np.tile([0.9, 0.8, 0.02], n // 3)
    boxes = tuple(
        Boxes.from_arrays(
            center=np.c_[20.0 * row + offset + 0.5 * k, np.full(n, 5.0), np.zeros(n)],
            size=np.tile([1.8, 4.2, 1.6], (n, 1)),
            yaw=np.zeros(n),
            velocity=np.tile([1.0, 0.0], (n, 1)),
            score=score,
            label=labels,
        )
        for k in range(frames)
    )
    tokens = tuple(f"warm-up-{k}" for k in range(frames))
    return SceneInput("warm-up", tokens, 0.5 * np.arange(frames), boxes)


def warm_up(
    config: TrackerConfig | Mapping[str, Any], scene: SceneInput | None = None, frames: int = 10
) -> float:
    """Compile (or load from numba's cache) the kernels that tracking with ``config`` runs, by
    tracking the first ``frames`` frames of ``scene`` (None: :func:`warm_up_scene`) once and
    throwing the tracks away; the seconds it took (0 without numba or frames). Call it before
    timing the tracking, so that compilation is not counted as tracking; process-pool workers
    forked afterwards inherit the compiled kernels. Changes no result: :func:`run_scene` is
    pure; it may run in a thread beside other work (e.g. reading the detections)."""
    from easypoly import _numba

    if not _numba.enabled():
        return 0.0
    config = as_config(config)
    scene = warm_up_scene(config, frames) if scene is None else scene
    if not scene.frames:
        return 0.0
    import time

    start = time.perf_counter()
    k = min(frames, len(scene.frames))
    run_scene(
        config,
        SceneInput(scene.name, scene.sample_tokens[:k], scene.timestamps[:k], scene.frames[:k]),
    )
    return time.perf_counter() - start


def assign_global_ids(results: list[SceneResult]) -> dict[str, TrackBoxes]:
    """Merge scene results in the given order into ``{sample_token: TrackBoxes}``.

    Scene k's local ids are offset by the ``num_ids`` of scenes 0..k-1, so ids are unique across
    the output and depend only on the scene order, not on how the scenes were run.
    """
    merged: dict[str, TrackBoxes] = {}
    offset = 0
    for result in results:
        for token, frame in zip(result.sample_tokens, result.tracks, strict=True):
            if token in merged:
                raise ValueError(f"sample token {token} appears in two scenes")
            merged[token] = TrackBoxes(frame.boxes, frame.ids + offset, frame.matched)
        offset += result.num_ids
    return merged
