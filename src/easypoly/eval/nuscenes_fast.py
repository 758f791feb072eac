"""The fast nuScenes evaluator under its documented name: re-exports :mod:`.nuscenes.fast`."""

from easypoly.eval.nuscenes.fast import (
    METRIC_WORST,
    MIN_RECALL,
    NUM_THRESHOLDS,
    SAMPLE_PERIOD,
    SUMMED_METRICS,
    THRESHOLD_METRICS,
    TRACKING_METRICS,
    BoxOutcomes,
    best_mota_threshold,
    box_outcomes,
    class_metric_data,
    evaluate_fast,
    metrics_from_prepared,
    recall_thresholds,
    summarize,
    tracking_config,
)

__all__ = [
    "METRIC_WORST",
    "MIN_RECALL",
    "NUM_THRESHOLDS",
    "SAMPLE_PERIOD",
    "SUMMED_METRICS",
    "THRESHOLD_METRICS",
    "TRACKING_METRICS",
    "BoxOutcomes",
    "best_mota_threshold",
    "box_outcomes",
    "class_metric_data",
    "evaluate_fast",
    "metrics_from_prepared",
    "recall_thresholds",
    "summarize",
    "tracking_config",
]
