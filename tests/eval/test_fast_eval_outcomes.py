"""``box_outcomes``: the evaluator's per-box verdict at the best-MOTA threshold adds up to the
summary's FP / FN / IDS per class, on the numba and the numpy paths alike, and asking for it
changes no figure."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numba_switch import numba_enabled

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.eval.nuscenes.fast import (
    best_mota_threshold,
    box_outcomes,
    class_metric_data,
    evaluate_fast,
)
from easypoly.eval.nuscenes.fast_data import prepare
from easypoly.eval.nuscenes.fast_match import MATCH, MISS, SWITCH, accumulate
from easypoly.sim.perturb import Perturbation, write_perturbed_submission


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    from easypoly.sim import simulate_world

    out = tmp_path_factory.mktemp("outcomes")
    w = simulate_world(out / "world", scenes=2, samples=10, seed=8)
    results = out / "r.json"
    noisy = Perturbation(drop=0.15, new_id=0.05, swap=0.05, jitter=0.8, false_positives=3.0)
    write_perturbed_submission(results, w.dataroot, w.version, w.split, seed=2, perturbation=noisy)
    summary = evaluate_fast(w.dataroot, w.version, w.split, results)
    return prepare(w.dataroot, w.version, w.split, results), summary


@pytest.mark.parametrize("compiled", [True, False])
def test_outcomes_add_up_to_the_summary(prepared, compiled):
    prep, summary = prepared
    label = summary["label_metrics"]
    seen = 0
    with numba_enabled(compiled):
        for c, name in enumerate(NUSCENES_TRACKING_CLASSES):
            gt, pred = prep.gt.take(prep.gt.label == c), prep.pred.take(prep.pred.label == c)
            out = box_outcomes(gt, pred)
            if np.isnan(label["fp"][name]):
                assert not out.active.any()
                continue
            seen += 1
            assert out.threshold == best_mota_threshold(class_metric_data(gt, pred))
            assert int((out.active & (out.pred_status == MISS)).sum()) == label["fp"][name]
            assert int((out.gt_status == MISS).sum()) == label["fn"][name]
            assert int((out.gt_status == SWITCH).sum()) == label["ids"][name]
            # A result is matched only when it takes part, and matches pair up one to one.
            assert not (~out.active & (out.pred_status != MISS)).any()
            assert (out.pred_status == MATCH).sum() == (out.gt_status == MATCH).sum()
            assert (out.pred_status == SWITCH).sum() == (out.gt_status == SWITCH).sum()
    assert seen >= 3 and summary["ids"] > 0


def test_keeping_result_status_changes_nothing(prepared):
    prep, _ = prepared
    c = NUSCENES_TRACKING_CLASSES.index("car")
    gt, pred = prep.gt.take(prep.gt.label == c), prep.pred.take(prep.pred.label == c)
    thresholds = np.unique(pred.score)[::7]
    plain = accumulate(gt, pred, thresholds)
    kept = accumulate(gt, pred, thresholds, keep_result_status=True)
    assert plain.result_status is None and kept.result_status.shape == (len(thresholds), len(pred))
    for field in ("status", "dist", "frame_id", "num_frames", "false_positives"):
        np.testing.assert_array_equal(getattr(plain, field), getattr(kept, field))
    fp = ((pred.score[None, :] >= thresholds[:, None]) & (kept.result_status == MISS)).sum(axis=1)
    np.testing.assert_array_equal(fp, kept.false_positives)
    json.dumps(kept.result_status.tolist())  # plain int8 codes
