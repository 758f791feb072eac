"""The fast evaluator's verdict on every box of a split (SplitErrors) and its error counts."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES

if TYPE_CHECKING:
    from easypoly.eval.nuscenes.fast_boxes import BoxTable, Frames

MISS, MATCH, SWITCH = 0, 1, 2


@dataclass(frozen=True, eq=False)
class SplitErrors:
    """Every box of a split as the fast evaluator judged it (:func:`split_errors`).

    ``gt`` and ``pred``: the evaluator's prepared boxes (range and point filters applied, tracks
    interpolated, result scores replaced by their track's mean), all classes; ``gt_status`` (G,)
    and ``pred_status`` (P,) int8 ``MISS`` / ``MATCH`` / ``SWITCH``; ``pred_active`` (P,) the
    results at or above their class's threshold; ``thresholds``: class -> the best-MOTA score
    threshold; ``summary``: the evaluator's metrics summary; ``scene_names``: the split's scenes;
    ``source``: (dataroot, version, split, results) for loading a scene's box geometry.
    """

    frames: Frames
    scene_names: list[str]
    gt: BoxTable
    pred: BoxTable
    gt_status: np.ndarray
    pred_status: np.ndarray
    pred_active: np.ndarray
    thresholds: dict[str, float]
    summary: dict
    source: tuple

    @property
    def false_positive(self) -> np.ndarray:
        """(P,) bool: results the evaluator counts as false positives."""
        return self.pred_active & (self.pred_status == MISS)

    def frame_counts(self) -> dict[str, np.ndarray]:
        """(F,) per-frame ``fp``, ``fn``, ``ids``, ``tp`` (matches, switches included) and ``gt``
        of the split's frames."""
        n = len(self.frames.tokens)

        def count(frames: np.ndarray, mask: np.ndarray) -> np.ndarray:
            return np.bincount(frames[mask], minlength=n)

        g, p = self.gt.frame, self.pred.frame
        return {
            "fp": count(p, self.false_positive),
            "fn": count(g, self.gt_status == MISS),
            "ids": count(g, self.gt_status == SWITCH),
            "tp": count(g, self.gt_status != MISS),
            "gt": count(g, np.ones(len(g), dtype=bool)),
        }

    def scene_counts(self) -> dict[str, np.ndarray]:
        """Per-scene sums of :meth:`frame_counts` and ``mota`` = 1 - (FP + FN + IDS) / GT over
        the scene (NaN without ground truth; not clipped at 0)."""
        per_frame = self.frame_counts()
        n = len(self.scene_names)
        out = {
            k: np.bincount(self.frames.scene, weights=v, minlength=n) for k, v in per_frame.items()
        }
        errors = out["fp"] + out["fn"] + out["ids"]
        with np.errstate(divide="ignore", invalid="ignore"):
            out["mota"] = np.where(out["gt"] > 0, 1.0 - errors / out["gt"], np.nan)
        return out

    def scene_frames(self, scene: int) -> np.ndarray:
        """Indices (into the split's frames) of the frames of scene ``scene``."""
        return np.flatnonzero(self.frames.scene == scene)

    def worst_scenes(self) -> np.ndarray:
        """Scene indices, worst first: lowest scene MOTA, then most errors."""
        c = self.scene_counts()
        errors = c["fp"] + c["fn"] + c["ids"]
        mota = np.where(np.isnan(c["mota"]), -np.inf, c["mota"])
        return np.lexsort((-errors, mota))


def split_errors(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    results: str | os.PathLike[str],
    classes: Sequence[str] | None = None,
) -> SplitErrors:
    """Evaluate ``results`` on ``split`` with the fast evaluator and keep its verdict on every
    box at each class's best-MOTA threshold (:func:`easypoly.eval.nuscenes.fast.box_outcomes`).
    ``classes`` restricts the boxes to those classes. Summed over the split, the false positives,
    misses and switches are the summary's FP, FN and IDS."""
    from easypoly.datasets.nuscenes import load_split
    from easypoly.eval.nuscenes.fast import best_mota_threshold, box_outcomes, metrics_from_prepared
    from easypoly.eval.nuscenes.fast_data import prepare

    prepared = prepare(dataroot, version, split, results)
    summary, per_class = metrics_from_prepared(prepared)
    gt, pred = prepared.gt, prepared.pred
    gt_status = np.zeros(len(gt), dtype=np.int8)
    pred_status = np.zeros(len(pred), dtype=np.int8)
    active = np.zeros(len(pred), dtype=bool)
    thresholds = {}
    wanted = NUSCENES_TRACKING_CLASSES if classes is None else tuple(classes)
    for c, name in enumerate(NUSCENES_TRACKING_CLASSES):
        gi = np.flatnonzero(gt.label == c)
        pi = np.flatnonzero(pred.label == c)
        if name not in wanted:
            continue
        thresholds[name] = best_mota_threshold(per_class[name])
        out = box_outcomes(gt.take(gi), pred.take(pi), thresholds[name])
        gt_status[gi], pred_status[pi], active[pi] = out.gt_status, out.pred_status, out.active
    keep_gt = np.isin(gt.label, [NUSCENES_TRACKING_CLASSES.index(n) for n in wanted])
    keep_pred = np.isin(pred.label, [NUSCENES_TRACKING_CLASSES.index(n) for n in wanted])
    names = [s.name for s in load_split(dataroot, version, split).scenes]
    return SplitErrors(
        frames=prepared.frames,
        scene_names=names,
        gt=gt.take(keep_gt),
        pred=pred.take(keep_pred),
        gt_status=gt_status[keep_gt],
        pred_status=pred_status[keep_pred],
        pred_active=active[keep_pred],
        thresholds=thresholds,
        summary=summary,
        source=(dataroot, version, split, results),
    )
