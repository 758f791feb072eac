"""Fast nuScenes tracking evaluation: the figures of the devkit's ``TrackingEval`` (nuscenes-devkit
1.2.0, ``tracking_nips_2019`` config) without the devkit, motmetrics or pandas.

:func:`evaluate_fast` returns the devkit's ``metrics_summary`` dictionary (AMOTA, AMOTP, recall,
MOTAR, GT, MOTA, MOTP, MT, ML, FAF, TP, FP, FN, IDS, FRAG, TID, LGD per class and overall, plus
``eval_time``, ``cfg`` and ``meta``) and agrees with it to floating-point summation order. It
reproduces the devkit's data preparation (:mod:`easypoly.eval.nuscenes.fast_data`: range, point and
bike-rack filters, per-track mean scores, interpolation with the devkit's inverted weight), its
matching (:mod:`easypoly.eval.nuscenes.fast_match`: motmetrics' continuity rule and assignment,
sklearn's distance arithmetic) and its recall-threshold sampling (:func:`recall_thresholds`).

All score thresholds of a class are matched in one pass over the frames, so the cost is about
that of two matching passes and grows linearly with the number of scenes.

Where it knowingly differs from the devkit (none of it arises with well-formed nuScenes data):
a submission without any box gets the no-detection figures (the devkit fails); boxes need no
``sample_token`` field; a point exactly on a bike rack's face may be classified differently
(own rotation arithmetic); split names resolve as :func:`easypoly.datasets.nuscenes.load_split`
resolves them (``splits.json`` first; the devkit's official lists for official names otherwise,
which imports ``nuscenes.utils.splits``), without the devkit's version/split compatibility check.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.datasets.nuscenes.submission import MAX_BOXES_PER_SAMPLE
from easypoly.eval.nuscenes.fast_boxes import BoxTable, Prepared
from easypoly.eval.nuscenes.fast_data import CLASS_RANGE, prepare
from easypoly.eval.nuscenes.fast_match import GATE, accumulate, clear_counts
from easypoly.io_utils import atomic_write_text

NUM_THRESHOLDS = 40
MIN_RECALL = 0.1
#: Seconds per sample the devkit assumes in TID and LGD.
SAMPLE_PERIOD = 0.5
#: Value given to a metric where a recall threshold is not reached (-1: derived from the data).
METRIC_WORST: dict[str, float] = {
    "amota": 0.0,
    "amotp": 2.0,
    "recall": 0.0,
    "motar": 0.0,
    "mota": 0.0,
    "motp": 2.0,
    "mt": 0.0,
    "ml": -1.0,
    "faf": 500,
    "gt": -1,
    "tp": 0.0,
    "fp": -1.0,
    "fn": -1.0,
    "ids": -1.0,
    "frag": -1.0,
    "tid": 20,
    "lgd": 20,
}
#: Metric names in the devkit's order (``label_metrics`` keys).
TRACKING_METRICS: tuple[str, ...] = (
    "amota",
    "amotp",
    "recall",
    "motar",
    "gt",
    "mota",
    "motp",
    "mt",
    "ml",
    "faf",
    "tp",
    "fp",
    "fn",
    "ids",
    "frag",
    "tid",
    "lgd",
)
#: Per-threshold metrics, in the order the devkit picks them at the best-MOTA threshold.
THRESHOLD_METRICS: tuple[str, ...] = (
    "gt",
    "tp",
    "motar",
    "mota",
    "motp",
    "faf",
    "mt",
    "ml",
    "fp",
    "fn",
    "ids",
    "frag",
    "recall",
    "tid",
    "lgd",
)
#: Metrics summed (not averaged) over classes.
SUMMED_METRICS = frozenset({"mt", "ml", "tp", "fp", "fn", "ids", "frag"})


def tracking_config() -> dict:
    """The devkit's serialised ``tracking_nips_2019`` configuration (the summary's ``cfg``)."""
    return {
        "tracking_names": list(NUSCENES_TRACKING_CLASSES),
        "pretty_tracking_names": {c: c.capitalize() for c in NUSCENES_TRACKING_CLASSES},
        "tracking_colors": {
            "bicycle": "C9",
            "bus": "C2",
            "car": "C0",
            "motorcycle": "C6",
            "pedestrian": "C5",
            "trailer": "C3",
            "truck": "C1",
        },
        "class_range": {
            c: CLASS_RANGE[c]
            for c in ("car", "truck", "bus", "trailer", "pedestrian", "motorcycle", "bicycle")
        },
        "dist_fcn": "center_distance",
        "dist_th_tp": GATE,
        "min_recall": MIN_RECALL,
        "max_boxes_per_sample": MAX_BOXES_PER_SAMPLE,
        "metric_worst": dict(METRIC_WORST),
        "num_thresholds": NUM_THRESHOLDS,
    }


def recall_thresholds(match_scores: np.ndarray, gt_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Score thresholds at the recalls 1.0, 0.977, ..., 0.1 (descending) from the scores of the
    matches at no threshold, as the devkit samples them: (40,) thresholds (NaN where the recall is
    not reached; ascending otherwise) and (40,) recalls (all NaN without matches)."""
    if not len(match_scores):
        return np.full(NUM_THRESHOLDS, np.nan), np.full(NUM_THRESHOLDS, np.nan)
    scores = np.sort(match_scores)[::-1]
    recall = np.arange(1, len(scores) + 1) / gt_count
    targets = np.linspace(MIN_RECALL, 1, NUM_THRESHOLDS).round(12)
    thresholds = np.interp(targets, recall, scores, right=0)
    thresholds[targets > recall.max()] = np.nan
    return thresholds[::-1].copy(), targets[::-1].copy()


def _metrics_at(counts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-threshold metric values from :func:`clear_counts` output, with the devkit's formulas."""
    objects = counts["num_objects"].astype(np.float64)
    tp = counts["num_matches"].astype(np.float64)
    ids = counts["num_switches"].astype(np.float64)
    fp = counts["num_false_positives"].astype(np.float64)
    fn = counts["num_misses"].astype(np.float64)
    frames = counts["num_frames"].astype(np.float64)
    detections = tp + ids
    errors = fn + ids + fp
    recall_match = tp / objects
    denominator = recall_match * objects
    with np.errstate(divide="ignore", invalid="ignore"):
        motar = np.where(
            denominator == 0,
            np.nan,
            np.maximum(0, 1 - (errors - (1 - recall_match) * objects) / denominator),
        )
        motp = np.where(detections == 0, np.nan, counts["dist_sum"] / detections)
        detected = counts["detected_objects"].astype(np.float64)
        tid = np.where(detected == 0, np.nan, counts["tid_sum"] * SAMPLE_PERIOD / detected)
        lgd = np.where(detected == 0, np.nan, counts["lgd_sum"] * SAMPLE_PERIOD / detected)
    return {
        "gt": objects,
        "tp": tp,
        "motar": motar,
        "mota": np.maximum(0, 1.0 - errors / objects),
        "motp": motp,
        "faf": fp / frames * 100,
        "mt": counts["mostly_tracked"].astype(np.float64),
        "ml": counts["mostly_lost"].astype(np.float64),
        "fp": fp,
        "fn": fn,
        "ids": ids,
        "frag": counts["frag"].astype(np.float64),
        "recall": detections / objects,
        "tid": tid,
        "lgd": lgd,
    }


def class_metric_data(gt: BoxTable, pred: BoxTable) -> dict[str, np.ndarray]:
    """The devkit's ``TrackingMetricData`` of one class: (40,) arrays ``confidence``,
    ``recall_hypo`` and one per metric of :data:`THRESHOLD_METRICS` (all NaN without ground
    truth; the metric's worst value where no threshold is reached)."""
    nan = np.full(NUM_THRESHOLDS, np.nan)
    data = {"confidence": nan.copy(), "recall_hypo": nan.copy()}
    data.update({m: nan.copy() for m in THRESHOLD_METRICS})
    gt_count = len(gt)
    if gt_count == 0:
        return data
    n_tracks = len(np.unique(gt.track))
    first = accumulate(gt, pred, np.array([-np.inf]), collect_scores=True)
    thresholds, recalls = recall_thresholds(first.match_scores, gt_count)
    data["confidence"], data["recall_hypo"] = thresholds, recalls
    reached = thresholds[~np.isnan(thresholds)]
    if not len(reached):
        worst = {"ml": n_tracks, "gt": gt_count, "fn": gt_count}
        for m in THRESHOLD_METRICS:
            value = METRIC_WORST[m]
            if value == -1:
                value = worst.get(m, np.nan)
            data[m] = np.full(NUM_THRESHOLDS, float(value))
        return data
    unique, repeats = np.unique(reached, return_counts=True)
    acc = accumulate(gt, pred, unique)
    values = _metrics_at(clear_counts(acc, gt.track))
    n_missing = NUM_THRESHOLDS - len(reached)
    for m in THRESHOLD_METRICS:
        data[m] = np.r_[np.full(n_missing, np.nan), np.repeat(values[m], repeats)]
    return data


@dataclass(frozen=True, eq=False)
class BoxOutcomes:
    """The evaluator's verdict on every box of one class at one score threshold.

    ``threshold``: the score threshold (the class's best-MOTA one by default; inf where the
    class reaches no recall threshold, so that no result takes part); ``gt_status`` (G,) int8
    ``MISS`` (a false negative), ``MATCH`` or ``SWITCH`` (an identity switch) of each
    ground-truth box; ``pred_status`` (P,) int8 ``MATCH`` / ``SWITCH`` of the results matched to
    a ground-truth box, ``MISS`` of the others; ``active`` (P,) bool, the results whose score
    reaches the threshold (the false positives are ``active & (pred_status == MISS)``). Summed
    over the split they are the summary's ``fn``, ``ids`` and ``fp`` of the class.
    """

    threshold: float
    gt_status: np.ndarray
    pred_status: np.ndarray
    active: np.ndarray


def best_mota_threshold(data: dict[str, np.ndarray]) -> float:
    """The score threshold at which :func:`summarize` reads a class's traditional metrics from
    its :func:`class_metric_data` (best MOTA, first of equals); inf where none is reached."""
    mota = data["mota"]
    if np.all(np.isnan(mota)):
        return float("inf")
    return float(data["confidence"][int(np.nanargmax(mota))])


def box_outcomes(gt: BoxTable, pred: BoxTable, threshold: float | None = None) -> BoxOutcomes:
    """Per-box outcomes of one class's prepared ground truth ``gt`` and results ``pred`` (as
    :func:`metrics_from_prepared` takes them) at ``threshold``, by default the threshold at which
    :func:`summarize` reads the class's traditional metrics (best MOTA, first of equals).

    The matching is :func:`~easypoly.eval.nuscenes.fast_match.accumulate` itself at that one
    threshold, so the counts are the evaluator's, not a re-implementation of them.
    """
    if threshold is None:
        threshold = best_mota_threshold(class_metric_data(gt, pred))
    active = pred.score >= threshold
    if len(gt) == 0 or not active.any():  # nothing to match: every ground-truth box is a miss
        none = np.zeros(len(pred), np.int8)
        return BoxOutcomes(threshold, np.zeros(len(gt), np.int8), none, active)
    acc = accumulate(gt, pred, np.array([threshold]), keep_result_status=True)
    return BoxOutcomes(threshold, acc.status[0], acc.result_status[0], active)


def summarize(per_class: dict[str, dict[str, np.ndarray]]) -> dict:
    """``label_metrics`` and overall figures from each class's metric data, as ``TrackingEval``
    aggregates them: traditional metrics at the threshold of best MOTA (first of equals), AMOTA /
    AMOTP as means over the 40 thresholds with unreached ones at their worst value."""
    label = {m: {c: float("nan") for c in per_class} for m in TRACKING_METRICS}
    for cls, data in per_class.items():
        mota = data["mota"]
        if not np.all(np.isnan(mota)):
            best = int(np.nanargmax(mota))
            for m in THRESHOLD_METRICS:
                label[m][cls] = float(data[m][best])
        for avg, source in (("amota", "motar"), ("amotp", "motp")):
            values = np.array(data[source], dtype=np.float64)
            if np.all(np.isnan(values)):
                label[avg][cls] = float("nan")
            else:
                values[np.isnan(values)] = METRIC_WORST[avg]
                label[avg][cls] = float(np.mean(values))
    summary: dict = {"label_metrics": label, "eval_time": None, "cfg": tracking_config()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for m in TRACKING_METRICS:
            values = list(label[m].values())
            agg = np.nansum if m in SUMMED_METRICS else np.nanmean
            summary[m] = float(agg(values)) if values else float("nan")
    return summary


def metrics_from_prepared(prepared: Prepared, *, show_progress: bool = False) -> tuple[dict, dict]:
    """(summary without ``eval_time`` / ``meta``, per-class metric data) of prepared boxes;
    ``show_progress``: a bar over the classes (where bars are on, :mod:`easypoly.progress`)."""
    from easypoly import progress

    per_class = {}
    n = len(NUSCENES_TRACKING_CLASSES)
    with progress.bar(total=n, desc="evaluating", unit="class", show=show_progress) as bar:
        for c, name in enumerate(NUSCENES_TRACKING_CLASSES):
            per_class[name] = class_metric_data(
                prepared.gt.take(prepared.gt.label == c),
                prepared.pred.take(prepared.pred.label == c),
            )
            bar.update()
    return summarize(per_class), per_class


def evaluate_fast(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    results_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
) -> dict:
    """nuScenes tracking metrics of the submission ``results_path`` on ``split`` of the dataroot.

    Returns the devkit's ``metrics_summary`` dictionary (NaN where the devkit gives NaN). With
    ``out_dir``, writes ``metrics_summary.json`` and ``metrics_details.json`` there as the devkit
    does. Raises :class:`~easypoly.errors.InputError` for an unreadable dataroot or submission
    (missing split samples, more than 500 boxes in a sample, unknown class, a tracking id twice in
    a sample, bad fields).
    """
    start = time.perf_counter()
    prepared = prepare(dataroot, version, split, results_path)
    summary, per_class = metrics_from_prepared(prepared, show_progress=True)
    summary["eval_time"] = time.perf_counter() - start
    summary["meta"] = prepared.meta
    if out_dir is not None:
        out = Path(out_dir)
        atomic_write_text(out / "metrics_summary.json", json.dumps(summary, indent=2))
        details = {
            cls: {key: np.asarray(values).tolist() for key, values in data.items()}
            for cls, data in per_class.items()
        }
        atomic_write_text(out / "metrics_details.json", json.dumps(details, indent=2))
    return summary
