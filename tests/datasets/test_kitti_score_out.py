"""``score_out="detector"``: result scores written back in the detections' own scale."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from easypoly.datasets.kitti.detection_files import ScoreScale, sigmoid
from easypoly.datasets.kitti.files import KittiObjects
from easypoly.datasets.kitti.run import MAX_LOGIT, SCORE_OUTPUTS, detector_scale_scores


def _rows(score) -> KittiObjects:
    n = len(score)
    return KittiObjects(
        frame=np.arange(n),
        track_id=np.zeros(n, dtype=np.int64),
        obj_type=np.array(["Car"] * n, dtype="<U16"),
        truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64),
        alpha=np.zeros(n),
        bbox=np.zeros((n, 4)),
        dimensions=np.ones((n, 3)),
        location=np.zeros((n, 3)),
        rotation_y=np.zeros(n),
        score=np.asarray(score, dtype=np.float64),
    )


def test_logits_come_back_and_probabilities_stay():
    logits = np.array([-0.93, 0.0, 2.6, 7.5, 15.7])
    rows = _rows(sigmoid(logits))
    back = detector_scale_scores(rows, ScoreScale("logit", "auto", -0.93, 15.7, 5))
    np.testing.assert_allclose(back.score, logits, atol=1e-8)
    assert np.all(np.diff(back.score) > 0)  # the ranking is kept
    for scale in ("probability", "raw"):
        same = detector_scale_scores(rows, ScoreScale(scale, "auto", 0.0, 1.0, 5))
        np.testing.assert_array_equal(same.score, rows.score)
    np.testing.assert_array_equal(detector_scale_scores(rows, None).score, rows.score)


def test_detection_scores_come_back_bit_for_bit():
    written = np.array([15.7313, 2.6089, -0.9342, 2.6089, 3.0])
    seen = sigmoid(written)
    seen[4] = seen[0]  # one tracker-side value for two written scores: ambiguous
    scale = ScoreScale("logit", "auto", -0.9342, 15.7313, 5)
    rows = _rows([seen[0], seen[1], seen[2], 0.5 * seen[1]])
    back = detector_scale_scores(rows, scale, (seen, written)).score
    assert back[1] == 2.6089 and back[2] == -0.9342  # exact, not logit(sigmoid(x))
    np.testing.assert_allclose(back[0], 15.7313, atol=1e-6)  # ambiguous: the logit
    np.testing.assert_allclose(back[3], np.log(0.5 * seen[1] / (1 - 0.5 * seen[1])))


def test_extreme_probabilities_are_clipped():
    rows = replace(_rows([0.0, 1.0, 1e-300]), score=np.array([0.0, 1.0, 1e-300]))
    back = detector_scale_scores(rows, ScoreScale("logit", "auto", -1.0, 1.0, 3))
    np.testing.assert_array_equal(back.score, [-MAX_LOGIT, MAX_LOGIT, -MAX_LOGIT])
    assert detector_scale_scores(_rows([]), ScoreScale("logit", "auto", 0, 1, 0)).score.size == 0


def test_track_split_rejects_unknown_score_out():
    from easypoly.config import load_config
    from easypoly.datasets.kitti.run import track_split

    assert SCORE_OUTPUTS == ("tracker", "detector")
    with pytest.raises(ValueError, match="score_out"):
        track_split(load_config("kitti"), [], None, score_out="logit")
