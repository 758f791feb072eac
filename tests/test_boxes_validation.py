"""``Boxes`` built from user arrays validates like the file readers (issue 11)."""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID
from easypoly.errors import InputError

CAR = CLASS_ID["car"]


def _arrays(**changes):
    base = {
        "center": [[10.0, 2.0, 1.0], [0.0, 0.0, 1.0]],
        "size": [[1.9, 4.5, 1.6], [0.6, 0.7, 1.8]],
        "yaw": [0.0, 1.0],
        "velocity": [[10.0, 0.0], [0.0, 1.0]],
        "score": [0.8, 0.6],
        "label": [CAR, CLASS_ID["pedestrian"]],
    }
    return {**base, **changes}


def test_valid_arrays_and_integral_float_labels():
    b = Boxes.from_arrays(**_arrays(label=[float(CAR), 4.0]))
    assert b.label.dtype == np.int64 and b.label.tolist() == [CAR, 4]
    assert Boxes.from_arrays(**_arrays(score=[2, 1])).score.dtype == np.float64  # integers ok
    assert len(Boxes.from_arrays([], np.zeros((0, 3)), [])) == 0


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"label": [CAR, -1]}, r"Boxes\.label row 1: -1 is not a class id"),
        (
            {"label": [99, CAR]},
            r"Boxes\.label row 0: 99 is not a class id \(0 to \d+, easypoly\.classes",
        ),
        ({"label": [CAR, 2.5]}, r"Boxes\.label row 1: 2\.5 is not an integer"),
        ({"label": [True, False]}, r"Boxes\.label: expected numbers, got bool"),
        ({"label": ["car", "car"]}, r"Boxes\.label: expected numbers"),
        ({"size": [[1.9, -4.5, 1.6], [1, 1, 1]]}, r"Boxes\.size row 0: .* must be positive"),
        ({"size": [[1.9, 4.5, 1.6], [1, 0, 1]]}, r"Boxes\.size row 1"),
        ({"score": ["0.8", "0.6"]}, r"Boxes\.score: expected numbers, got <U3"),
        ({"score": [True, True]}, r"Boxes\.score: expected numbers, got bool"),
        ({"score": [0.8, np.nan]}, r"Boxes\.score row 1: nan is not finite"),
        ({"center": [[np.inf, 0, 0], [0, 0, 0]]}, r"Boxes\.center row 0: .* not finite"),
        ({"velocity": [[0, 0], [np.nan, 0]]}, r"Boxes\.velocity row 1"),
        ({"yaw": [0.0, np.nan]}, r"Boxes\.yaw row 1"),
        ({"center": [[1.0, 2.0], [3.0, 4.0]]}, r"Boxes\.center: expected 2 x 3 values"),
        ({"score": [0.8]}, r"Boxes\.score: expected 2 values"),
        ({"center": [[1, 2, 3], ["a", 5, 6]]}, r"Boxes\.center: expected numbers"),
    ],
)
def test_invalid_arrays_are_named(changes, message):
    with pytest.raises(InputError, match=message):
        Boxes.from_arrays(**_arrays(**changes))


def test_from_nuscenes_validates_the_quaternion():
    kwargs = {"translation": [[0, 0, 1]], "size": [[1, 2, 1]], "label": [CAR]}
    assert Boxes.from_nuscenes(rotation=[[1, 0, 0, 0]], **kwargs).yaw.tolist() == [0.0]
    with pytest.raises(InputError, match=r"Boxes\.rotation row 0"):
        Boxes.from_nuscenes(rotation=[[0, 0, 0, 0]], **kwargs)
    with pytest.raises(InputError, match=r"Boxes\.size row 0"):
        Boxes.from_nuscenes(rotation=[[1, 0, 0, 0]], **{**kwargs, "size": [[-1, 2, 1]]})


def test_constructor_checks_dtypes_and_validate_checks_values():
    good = Boxes.from_arrays(**_arrays())
    with pytest.raises(InputError, match=r"Boxes\.label must be an integer array, got float64"):
        good.replace(label=good.label.astype(float))
    with pytest.raises(InputError, match=r"Boxes\.score must be a float array, got <U3"):
        good.replace(score=np.array(["0.8", "0.6"]))
    with pytest.raises(InputError, match=r"Boxes\.center must be a float array, got list"):
        Boxes(
            [[0.0, 0.0, 0.0]],
            np.ones((1, 3)),
            np.zeros(1),
            np.zeros((1, 2)),
            np.ones(1),
            np.zeros(1, int),
        )
    wrapped = good.replace(label=np.array([CAR, -1]))  # the hot path does not look at values
    with pytest.raises(InputError, match=r"Boxes\.label row 1: -1"):
        wrapped.validate()
    assert good.validate() is good
