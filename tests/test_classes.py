"""The open class vocabulary: a config registers new classes, and a class new to easypoly is
tracked exactly like a built-in one with the same values."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from scenes import make_scene

from easypoly.classes import (
    BUILTIN_CLASSES,
    CLASS_ID,
    class_id,
    class_name,
    class_names,
    register_classes,
)
from easypoly.config import config_from_dict, load_config
from easypoly.errors import InputError
from easypoly.tracker import Tracker


def _with_copy(data, source: str, target: str):
    """``data`` (a config dict) with every per-class mapping that has ``source`` given the same
    value for ``target`` too."""
    if isinstance(data, dict):
        out = {k: _with_copy(v, source, target) for k, v in data.items()}
        if source in out:
            out[target] = out[source]
        return out
    return data


def _run(config, frames):
    tracker = Tracker(config)
    return [tracker.step(0.5 * k, boxes) for k, boxes in enumerate(frames)]


def test_builtin_ids_are_fixed_and_registration_is_idempotent():
    assert class_names()[: len(BUILTIN_CLASSES)] == BUILTIN_CLASSES
    assert [class_id(n) for n in BUILTIN_CLASSES] == list(range(len(BUILTIN_CLASSES)))
    register_classes(["regular_vehicle", "car", "wheelchair", "regular_vehicle"])
    n = len(BUILTIN_CLASSES)
    assert class_id("regular_vehicle") == n and class_id("wheelchair") == n + 1
    assert class_name(n + 1) == "wheelchair" and len(CLASS_ID) == n + 2
    register_classes(["wheelchair"])
    assert len(class_names()) == n + 2


@pytest.mark.parametrize("name", ["", "default", 3])
def test_bad_class_names_are_refused(name):
    with pytest.raises(ValueError, match="invalid class name"):
        register_classes([name])


def test_a_new_class_like_a_known_one_is_warned_about(caplog):
    with caplog.at_level(logging.INFO, logger="easypoly.classes"):
        config = config_from_dict({"classes": ["car", "pedestrain", "van"]})
    messages = {r.levelname: r.getMessage() for r in caplog.records}
    assert "did you mean 'pedestrian'" in messages["WARNING"]
    assert messages["INFO"] == f"new class 'van' (id {len(BUILTIN_CLASSES) + 1})"
    assert config.lifecycle.params("van").max_age == config.lifecycle.max_age.get("default")


def test_unknown_names_and_ids_are_named():
    with pytest.raises(KeyError, match="unknown class 'stroller'.*register_classes"):
        class_id("stroller")
    with pytest.raises(KeyError, match="no class has id 99"):
        class_name(99)


def test_a_config_registers_its_new_classes_and_keys_values_by_them():
    config = load_config(
        "easypoly", {"classes": ["car", "e_scooter"], "lifecycle.max_age.e_scooter": 4}
    )
    assert class_id("e_scooter") == len(BUILTIN_CLASSES)
    assert config.lifecycle.params("e_scooter").max_age == 4
    # a per-class key must still be a known class
    with pytest.raises(InputError, match="unknown class 'e_scoter'"):
        load_config("easypoly", {"lifecycle.max_age.e_scoter": 4})


def test_a_renamed_class_tracks_exactly_as_the_builtin_it_copies():
    frames = list(make_scene("s", seed=3, frames=20, objects=8).frames)
    base = load_config("easypoly", {"classes": ["car", "pedestrian"]})
    data = _with_copy(base.to_dict(), "car", "automobile")
    data["classes"] = ["automobile", "pedestrian"]
    renamed = config_from_dict(data)
    car, automobile = class_id("car"), class_id("automobile")
    relabelled = [b.replace(label=np.where(b.label == car, automobile, b.label)) for b in frames]
    expected, got = _run(base, frames), _run(renamed, relabelled)
    assert sum(len(t) for t in got) > 50
    same_track: dict[int, int] = {}  # ids differ (births are numbered in class-id order)
    for want, have in zip(expected, got, strict=True):
        w, h = np.lexsort(want.boxes.center.T[::-1]), np.lexsort(have.boxes.center.T[::-1])
        np.testing.assert_array_equal(have.boxes.center[h], want.boxes.center[w])
        np.testing.assert_array_equal(have.boxes.score[h], want.boxes.score[w])
        wanted_label = np.where(want.boxes.label == car, automobile, want.boxes.label)
        np.testing.assert_array_equal(have.boxes.label[h], wanted_label[w])
        for a, b in zip(want.ids[w].tolist(), have.ids[h].tolist(), strict=True):
            assert same_track.setdefault(a, b) == b
    assert len(set(same_track.values())) == len(same_track)
    # cars are not among the renamed config's classes: they are dropped at input
    assert all(len(t) == 0 or (t.boxes.label != car).all() for t in _run(renamed, frames))


def test_a_class_registered_after_the_tracker_was_built_is_refused():
    frames = list(make_scene("s", seed=1, frames=2).frames)
    tracker = Tracker(load_config("fastpoly"))
    register_classes(["golf_cart"])
    late = frames[0].replace(label=np.full(len(frames[0]), class_id("golf_cart")))
    with pytest.raises(InputError, match="'golf_cart' was registered after this tracker"):
        tracker.step(0.0, late)
