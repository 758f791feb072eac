"""Per-class life-cycle and matcher settings (min_hit, punish_num, score_update, matcher).

Classes never compete in the tracker, so a multi-class tracker whose classes disagree on these
settings must give, class by class, exactly what a one-class tracker with that class's values
as plain scalars gives (the oracle).
"""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID
from easypoly.config import config_from_dict, load_config
from easypoly.config.schema import PerClass, TrackerConfig, for_class
from easypoly.errors import InputError
from easypoly.tracker import Tracker

CLASSES = ("car", "pedestrian", "cyclist")
PER_CLASS = {
    "lifecycle.min_hit": {"default": 1, "pedestrian": 3, "cyclist": 2},
    "lifecycle.punish_num": {"default": 0, "car": 2, "cyclist": 1},
    "lifecycle.score_update": {
        "default": "parallel", "pedestrian": "detection", "cyclist": "multiply"
    },
    "association.matcher": {"default": "hungarian", "pedestrian": "greedy", "cyclist": "dto"},
}  # fmt: skip


def _kitti(values: dict) -> TrackerConfig:
    """The kitti preset with the dotted keys of ``values`` replaced (not merged: the preset's
    own per-class values must not leak into these tests)."""
    data = load_config("kitti").to_dict()
    for key, value in values.items():
        *parents, last = key.split(".")
        node = data
        for part in parents:
            node = node[part]
        node[last] = value
    return config_from_dict(data)


def _scene(seed: int, frames: int = 40) -> list[Boxes]:
    """Objects of the three classes moving straight, with noise, missed frames and clutter."""
    rng = np.random.default_rng(seed)
    n = 12
    label = np.array([CLASS_ID[CLASSES[i % 3]] for i in range(n)])
    start = rng.uniform(-20, 20, (n, 2))
    vel = rng.normal(0, 1.0, (n, 2))
    size = np.where(label[:, None] == CLASS_ID["car"], [1.8, 4.2, 1.6], [0.7, 1.2, 1.7])
    out = []
    for f in range(frames):
        seen = rng.random(n) > 0.2
        k = int(seen.sum())
        xy = start[seen] + vel[seen] * f * 0.1 + rng.normal(0, 0.08, (k, 2))
        clutter = int(rng.integers(0, 3))
        c_label = rng.choice([CLASS_ID[c] for c in CLASSES], clutter)
        c_xy = rng.uniform(-20, 20, (clutter, 2))
        lab = np.concatenate([label[seen], c_label])
        center = np.concatenate([np.c_[xy, np.zeros(k)], np.c_[c_xy, np.zeros(clutter)]])
        wlh = np.concatenate([size[seen], np.tile([1.0, 1.0, 1.0], (clutter, 1))])
        yaw = np.concatenate([np.arctan2(vel[seen, 1], vel[seen, 0]), np.zeros(clutter)])
        score = rng.uniform(0.3, 1.0, lab.size)
        out.append(Boxes.from_arrays(center=center, size=wlh, yaw=yaw, score=score, label=lab))
    return out


def _per_class_outputs(config, frames, only: str | None = None):
    """Per frame: ``{class: (sorted rows [x, y, score], their ids)}``."""
    tracker = Tracker(config)
    result = []
    for f, dets in enumerate(frames):
        if only is not None:
            dets = dets.take(np.flatnonzero(dets.label == CLASS_ID[only]))
        out = tracker.step(f * 0.1, dets)
        frame = {}
        for c in CLASSES if only is None else (only,):
            sel = np.flatnonzero(out.boxes.label == CLASS_ID[c])
            rows = np.c_[out.boxes.center[sel, :2], out.boxes.score[sel]]
            order = np.lexsort(rows.T[::-1])
            frame[c] = (rows[order], out.ids[sel][order])
        result.append(frame)
    return result


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_per_class_settings_equal_one_class_trackers(seed):
    frames = _scene(seed)
    mixed = _kitti(PER_CLASS)
    together = _per_class_outputs(mixed, frames)
    for c in CLASSES:
        scalars = {key: PerClass[object](value).get(c) for key, value in PER_CLASS.items()}
        alone = _per_class_outputs(_kitti({"classes": [c], **scalars}), frames, c)
        id_map: dict[int, int] = {}
        for f, (a, b) in enumerate(zip(together, alone, strict=True)):
            rows_a, ids_a = a[c]
            rows_b, ids_b = b[c]
            np.testing.assert_array_equal(rows_a, rows_b, err_msg=f"{c}, frame {f}")
            for i, j in zip(ids_a.tolist(), ids_b.tolist(), strict=True):
                assert id_map.setdefault(i, j) == j, f"{c}, frame {f}: id {i} changed"
        assert len(set(id_map.values())) == len(id_map)


def test_scalars_stay_scalars_and_mappings_resolve():
    plain = load_config("kitti", {"lifecycle.min_hit": 2, "association.matcher": "greedy"})
    assert plain.lifecycle.min_hit == 2 and plain.association.matcher == "greedy"
    assert plain.to_dict()["lifecycle"]["min_hit"] == 2
    mixed = _kitti(PER_CLASS)
    assert mixed.to_dict()["lifecycle"]["min_hit"] == PER_CLASS["lifecycle.min_hit"]
    assert config_from_dict(mixed.to_dict()) == mixed
    params = {c: mixed.lifecycle.params(c) for c in CLASSES}
    assert [params[c].min_hit for c in CLASSES] == [1, 3, 2]
    assert [params[c].punish_num for c in CLASSES] == [2, 0, 1]
    assert [params[c].update_mode for c in CLASSES] == ["parallel", "detection", "multiply"]
    assert mixed.association.kwargs("pedestrian")["matcher"] == "greedy"
    assert for_class(mixed.association.matcher, "car") == "hungarian"


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"lifecycle.min_hit": {"default": 0}}, r"lifecycle\.min_hit\.default: .*greater"),
        ({"lifecycle.punish_num": {"default": -1}}, r"lifecycle\.punish_num\.default"),
        ({"association.matcher": {"default": "auction"}}, r"unknown matcher 'auction'"),
        ({"lifecycle.score_update": {"carr": "detection"}}, r"unknown class 'carr'"),
    ],
)
def test_bad_per_class_values_are_named(overrides, message):
    with pytest.raises(InputError, match=message):
        _kitti(overrides)


def test_per_class_mapping_over_a_bare_default_keeps_it_for_the_other_classes():
    # the schema's bare min_hit (1) is the default of the classes the mapping leaves out
    c = _kitti({"lifecycle.min_hit": {"car": 3}})
    assert c.lifecycle.min_hit.resolve(CLASSES) == {"car": 3, "pedestrian": 1, "cyclist": 1}
