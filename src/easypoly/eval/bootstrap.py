"""Scene bootstrap of the nuScenes tracking metrics: intervals for AMOTA and for the difference
of two trackers on the same split.

A bootstrap sample draws the split's scenes with replacement; every drawn copy of a scene keeps
its own frames and track identities (renumbered so that copies never meet), and the metrics are
recomputed exactly as the fast evaluator computes them on the whole split (recall thresholds,
best-MOTA threshold and all), since AMOTA does not decompose over scenes. The comparison is
paired: both trackers are scored on the same draws, so the interval of their difference is
much narrower than the two intervals side by side.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.eval.nuscenes.fast import metrics_from_prepared
from easypoly.eval.nuscenes.fast_boxes import BoxTable, Prepared

__all__ = [
    "PairedBootstrap",
    "draw_amota",
    "paired_bootstrap",
    "resample_scenes",
    "scene_draws",
]


def _scene_rows(table: BoxTable, first_frame: np.ndarray) -> list[np.ndarray]:
    """Row indices of ``table`` per scene (frames are grouped by scene, so slices)."""
    bounds = np.searchsorted(table.frame, first_frame)
    bounds = np.r_[bounds, len(table)]
    return [np.arange(bounds[s], bounds[s + 1]) for s in range(len(first_frame))]


class _SceneIndex:
    """Per-scene frame spans and box rows of a prepared split, for fast resampling."""

    def __init__(self, prepared: Prepared) -> None:
        scene = prepared.frames.scene
        self.n_scenes = int(scene.max()) + 1 if len(scene) else 0
        self.first = np.searchsorted(scene, np.arange(self.n_scenes))
        self.length = np.diff(np.r_[self.first, len(scene)])
        self.gt_rows = _scene_rows(prepared.gt, self.first)
        self.pred_rows = _scene_rows(prepared.pred, self.first)
        self.gt_tracks = int(prepared.gt.track.max()) + 1 if len(prepared.gt) else 0
        self.pred_tracks = int(prepared.pred.track.max()) + 1 if len(prepared.pred) else 0


def _resampled(table: BoxTable, rows, index: _SceneIndex, scenes, n_tracks: int) -> BoxTable:
    parts = [rows[s] for s in scenes]
    take = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    out = table.take(take)
    counts = np.array([len(p) for p in parts], dtype=np.int64)
    copy = np.repeat(np.arange(len(scenes)), counts)
    new_first = np.r_[0, np.cumsum(index.length[scenes])[:-1]]
    scenes = np.asarray(scenes, dtype=np.int64)
    frame = out.frame - index.first[scenes][copy] + new_first[copy]
    return replace(out, frame=frame, track=out.track + copy * max(n_tracks, 1))


def resample_scenes(prepared: Prepared, scenes: np.ndarray, index=None) -> Prepared:
    """``prepared`` restricted to the scene indices ``scenes`` (K,), in that order, repeats
    allowed (each copy is a scene of its own). ``index``: a cached scene index of ``prepared``."""
    index = _SceneIndex(prepared) if index is None else index
    scenes = np.asarray(scenes, dtype=np.int64)
    f = prepared.frames
    frame_rows = (
        np.concatenate(
            [np.arange(index.first[s], index.first[s] + index.length[s]) for s in scenes]
        )
        if len(scenes)
        else np.zeros(0, np.int64)
    )
    frames = replace(
        f,
        tokens=[f.tokens[i] for i in frame_rows.tolist()],
        scene=np.repeat(np.arange(len(scenes)), index.length[scenes]),
        timestamp=f.timestamp[frame_rows],
        ego_xy=f.ego_xy[frame_rows],
    )
    gt = _resampled(prepared.gt, index.gt_rows, index, scenes, index.gt_tracks)
    pred = _resampled(prepared.pred, index.pred_rows, index, scenes, index.pred_tracks)
    return Prepared(frames=frames, gt=gt, pred=pred, meta=prepared.meta)


def _amota(prepared: Prepared) -> tuple[float, dict[str, float]]:
    summary, _ = metrics_from_prepared(prepared)
    return summary["amota"], dict(summary["label_metrics"]["amota"])


@dataclass(frozen=True)
class PairedBootstrap:
    """AMOTA of two trackers A and B on one split, with scene-bootstrap percentile intervals.

    ``a``, ``b``: AMOTA on the whole split; ``diff = b - a``; ``diff_low`` / ``diff_high`` the
    interval of the difference at level ``level``; ``draws`` (n,) bootstrap differences;
    ``per_class`` ``{class: (a, b, low, high)}`` for the classes with ground truth.
    """

    a: float
    b: float
    diff_low: float
    diff_high: float
    level: float
    draws: np.ndarray
    per_class: dict[str, tuple[float, float, float, float]]

    @property
    def diff(self) -> float:
        return self.b - self.a


def scene_draws(prepared: Prepared, n: int = 200, seed: int = 0) -> np.ndarray:
    """(n, S) scene indices: ``n`` draws with replacement of the S scenes of ``prepared``'s
    split. The same split and ``seed`` give the same draws, so trackers scored on them
    separately (:func:`draw_amota`) are paired."""
    n_scenes = _SceneIndex(prepared).n_scenes
    return np.random.default_rng(seed).integers(0, n_scenes, (n, n_scenes))


def draw_amota(prepared: Prepared, draws: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """AMOTA of ``prepared`` on each draw of :func:`scene_draws`: (n,) overall and per class
    (n,) each (NaN where a draw holds no ground truth of the class)."""
    index = _SceneIndex(prepared)
    overall = np.empty(len(draws))
    per_class = {c: np.full(len(draws), np.nan) for c in NUSCENES_TRACKING_CLASSES}
    for k, scenes in enumerate(draws):
        overall[k], classes = _amota(resample_scenes(prepared, scenes, index))
        for c, value in classes.items():
            per_class[c][k] = value
    return overall, per_class


def paired_bootstrap(
    a: Prepared,
    b: Prepared,
    n: int = 200,
    seed: int = 0,
    level: float = 0.95,
    a_draws: tuple[np.ndarray, dict[str, np.ndarray]] | None = None,
) -> PairedBootstrap:
    """Paired scene bootstrap of ``AMOTA(b) - AMOTA(a)`` (same split, same ground truth):
    ``n`` draws of the scenes with replacement (seeded), percentile interval at ``level``.
    ``a_draws``: ``draw_amota(a, scene_draws(a, n, seed))`` when already computed (one
    baseline against many trackers). Classes without ground truth in a draw are skipped in it."""
    if a.frames.tokens != b.frames.tokens:
        raise ValueError("paired bootstrap needs both results prepared on the same split")
    draws = scene_draws(a, n, seed)
    full_a, cls_a = _amota(a)
    full_b, cls_b = _amota(b)
    da, ca = draw_amota(a, draws) if a_draws is None else a_draws
    db, cb = draw_amota(b, draws)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(db - da, [tail, 100 - tail])
    per_class = {}
    for c in NUSCENES_TRACKING_CLASSES:
        diff = cb[c] - ca[c]
        diff = diff[np.isfinite(diff)]
        if np.isfinite(cls_a[c]) and diff.size:
            lo, hi = np.percentile(diff, [tail, 100 - tail])
            per_class[c] = (cls_a[c], cls_b[c], float(lo), float(hi))
    return PairedBootstrap(full_a, full_b, float(low), float(high), level, db - da, per_class)
