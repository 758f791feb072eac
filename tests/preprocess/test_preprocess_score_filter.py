"""Per-class score filter."""

import numpy as np
import pytest

from easypoly.boxes import Boxes
from easypoly.classes import class_id
from easypoly.errors import InputError
from easypoly.preprocess import ScoreFilter, score_filter


def _boxes(scores, names):
    n = len(scores)
    return Boxes.from_arrays(
        np.zeros((n, 3)),
        np.ones((n, 3)),
        np.zeros(n),
        score=np.array(scores, dtype=float),
        label=np.array([class_id(c) for c in names]),
    )


def test_per_class_thresholds_and_default():
    boxes = _boxes(
        [0.10, 0.20, 0.15, 0.0, 0.05, 0.3],
        ["car", "car", "bicycle", "truck", "pedestrian", "pedestrian"],
    )
    sf = ScoreFilter({"car": 0.16, "bicycle": 0.14, "truck": 0.0}, default=0.1)
    np.testing.assert_array_equal(sf.keep(boxes), [1, 2, 3, 5])
    np.testing.assert_array_equal(sf.mask(boxes), [False, True, True, True, False, True])
    kept = sf(boxes)
    np.testing.assert_array_equal(kept.score, [0.20, 0.15, 0.0, 0.3])
    np.testing.assert_array_equal(score_filter(boxes, {"car": 0.16}, 0.1), [1, 2, 5])


def test_threshold_is_inclusive():
    boxes = _boxes([0.16, 0.159999], ["car", "car"])
    np.testing.assert_array_equal(ScoreFilter({"car": 0.16}).keep(boxes), [0])


def test_fastpoly_rule_drops_a_score_equal_to_the_threshold():
    """Fast-Poly keeps scores strictly above the threshold: a truck scoring 0 with threshold 0
    passes the inclusive filter only (the fastpoly preset sets keep_at_threshold: false)."""
    boxes = _boxes([0.0, 0.01, 0.16], ["truck", "truck", "car"])
    strict = ScoreFilter({"truck": 0.0, "car": 0.16}, inclusive=False)
    np.testing.assert_array_equal(strict.keep(boxes), [1])
    np.testing.assert_array_equal(ScoreFilter({"truck": 0.0, "car": 0.16}).keep(boxes), [0, 1, 2])
    from easypoly.config import load_config

    fastpoly = load_config("fastpoly").preprocess.score_filter(("car", "truck"))
    np.testing.assert_array_equal(fastpoly.keep(boxes), [1])


def test_empty_boxes():
    assert ScoreFilter({"car": 0.5}).keep(Boxes.empty()).size == 0
    assert len(ScoreFilter({"car": 0.5})(Boxes.empty())) == 0


def test_unknown_class_name_is_an_input_error():
    with pytest.raises(InputError, match="unknown class name.*'cars'"):
        ScoreFilter({"cars": 0.1})
