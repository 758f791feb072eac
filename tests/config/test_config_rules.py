"""What a YAML file builds on, per-class overrides over a bare value, numbers that are not
numbers (NaN, inf, booleans), and saved configs that reload to the same run (issue 11)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scenes import make_scene

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.config import (
    TrackerConfig,
    config_from_dict,
    config_to_yaml,
    load_config,
    parse_overrides,
    preset_names,
    save_config,
)
from easypoly.errors import InputError
from easypoly.pipeline.scene import run_scene

NU = NUSCENES_TRACKING_CLASSES


def _write(path, text):
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- base rule


def test_partial_file_extends_the_default_preset(tmp_path):
    run = _write(tmp_path / "run.yaml", "association: {matcher: greedy}\n")
    c = load_config(run)
    easy = load_config("easypoly")
    assert c.association.matcher == "greedy"
    # everything else is the easypoly preset's, not the schema defaults'
    assert c == load_config("easypoly", {"association.matcher": "greedy"})
    assert c.filter.dmm.enabled and c.preprocess.score_threshold == easy.preprocess.score_threshold
    # the caller's default preset (easypoly kitti track: kitti)
    k = load_config(run, default_base="kitti")
    assert k == load_config("kitti", {"association.matcher": "greedy"})


@pytest.mark.parametrize("base", ["none", "[]"])
def test_base_none_means_schema_defaults(tmp_path, base):
    run = _write(tmp_path / "run.yaml", f"base: {base}\nassociation: {{matcher: greedy}}\n")
    assert load_config(run) == config_from_dict({"association": {"matcher": "greedy"}})
    assert not load_config(run).filter.dmm.enabled
    # config_from_dict is the schema defaults plus the data: a base may only say so
    assert config_from_dict({"base": "none"}) == TrackerConfig()
    with pytest.raises(InputError, match="takes no 'base'"):
        config_from_dict({"base": "fastpoly"})


def test_named_base_and_chains(tmp_path):
    run = _write(tmp_path / "run.yaml", "base: fastpoly\nlifecycle: {punish_num: 0}\n")
    assert load_config(run) == load_config("fastpoly", {"lifecycle.punish_num": 0})
    # a file after another layer in a '+' chain goes on top of that layer
    part = _write(tmp_path / "part.yaml", "lifecycle: {punish_num: 0}\n")
    assert load_config(f"fastpoly+{part}") == load_config(run)
    # ... and first in a chain it extends the default preset
    assert load_config(f"{part}+easypoly_lm") == load_config(
        "easypoly+easypoly_lm", {"lifecycle.punish_num": 0}
    )
    # a file used as a base without a base of its own extends the default preset too
    child = _write(tmp_path / "child.yaml", "base: part.yaml\nassociation: {matcher: mnn}\n")
    expected = load_config("easypoly", {"lifecycle.punish_num": 0, "association.matcher": "mnn"})
    assert load_config(child) == expected


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "is empty"),
        ("# just a comment\n", "is empty"),
        ("{}\n", "is empty"),
        ("base:\nlifecycle: {punish_num: 0}\n", "'base' must be a preset name"),
        ("base: [none, fastpoly]\n", "cannot be combined"),
        ("base: [fastpoly, 3]\n", "'base' must be a preset name"),
    ],
)
def test_bad_files(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        load_config(_write(tmp_path / "bad.yaml", text))


def test_complete_config_stands_alone_and_a_truncated_one_is_an_error(tmp_path):
    kitti = load_config("kitti", {"lifecycle.max_age.car": 7})
    data = kitti.to_dict()
    full = _write(tmp_path / "full.yaml", yaml.safe_dump(data))  # no base key
    assert load_config(full) == kitti
    del data["lifecycle"]["max_age"]
    cut = _write(tmp_path / "cut.yaml", yaml.safe_dump(data))
    with pytest.raises(InputError, match=r"cut\.yaml sets every section.*lifecycle\.max_age"):
        load_config(cut)
    _write(cut, "base: none\n" + cut.read_text())
    assert load_config(cut).lifecycle.max_age == TrackerConfig().lifecycle.max_age


def test_help_texts_state_the_rule():
    from easypoly.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    kitti = next(a for a in sub["kitti"]._actions if a.dest == "kitti_command").choices
    for command, preset in (
        (sub["track"], "easypoly"),
        (sub["demo"], "easypoly"),
        (kitti["track"], "kitti"),
    ):
        text = next(a.help for a in command._actions if a.dest == "config")
        assert f"default preset ({preset})" in text and "base: none" in text


# --------------------------------------------------------------------------- per-class values


def test_per_class_override_of_a_bare_value_keeps_it_for_the_other_classes(tmp_path):
    base = load_config("easypoly")
    assert base.lifecycle.max_age.root == {"default": 20}
    c = load_config("easypoly", {"lifecycle.max_age.pedestrian": 10})
    assert c.lifecycle.max_age.resolve(NU) == {**dict.fromkeys(NU, 20), "pedestrian": 10}
    # the same from a YAML file, and for a field that takes a bare value or a mapping
    run = _write(tmp_path / "run.yaml", "lifecycle: {max_age: {pedestrian: 10}}\n")
    assert load_config(run) == c
    m = load_config("easypoly", {"association.matcher.pedestrian": "greedy"})
    assert m.association.matcher.resolve(NU) == {**dict.fromkeys(NU, "dto"), "pedestrian": "greedy"}
    # over the schema defaults too (a bare value there as well)
    d = config_from_dict({"lifecycle": {"min_hit": {"car": 3}}})
    assert d.lifecycle.min_hit.resolve(NU) == {**dict.fromkeys(NU, 1), "car": 3}
    # a bare value still replaces a mapping; later dotted keys refine earlier ones
    assert load_config("fastpoly", {"lifecycle.max_age": 7}).lifecycle.max_age.root == {
        "default": 7
    }
    e = load_config("fastpoly", {"lifecycle.max_age": 7, "lifecycle.max_age.car": 30})
    assert e.lifecycle.max_age.resolve(NU) == {**dict.fromkeys(NU, 7), "car": 30}


# --------------------------------------------------------------------------- numbers


@pytest.mark.parametrize(
    "override",
    [
        "preprocess.score_threshold.car=nan",
        "preprocess.score_threshold=.nan",
        "lifecycle.death.threshold.car=.nan",
        "association.stage1.threshold=nan",
        "association.stage1.gate_distance=.inf",
        "preprocess.nms.scale.bicycle=.inf",
        "lifecycle.score_predict.decay.car=.nan",
        "filter.dmm.r_high=.inf",
        "filter.dmm.weight_floor=.nan",
        "filter.dmm.scale_max=.inf",
        "motion.bicycle.rear_ratio=.nan",
        "motion.params.car={pos_std: .nan}",
        "motion.params.default.p0_fixed={pos: .inf}",
        "offline.prune.min_score=.nan",
        "offline.smoothing.accel_noise.car=.inf",
        "lifecycle.hits_tau=.inf",
        "lifecycle.max_age=true",
        "lifecycle.max_age.car=false",
        "lifecycle.min_hit=true",
        "lifecycle.punish_num.car=true",
        "filter.size.window=true",
        "preprocess.score_threshold.car=true",
        "filter.dmm.r_low=false",
        "offline.gaps.max_gap=true",
        "motion.params.car={pos_std: true}",
        "motion.params.default.q_fixed={pos: true}",
    ],
)
def test_nan_inf_and_booleans_are_rejected(override):
    key = override.partition("=")[0]
    with pytest.raises(InputError, match=rf"{key.split('.')[0]}\..*(NaN|finite|boolean|number)"):
        load_config("fastpoly", parse_overrides([override]))


def test_thresholds_may_be_infinite():
    c = load_config("fastpoly", parse_overrides(["preprocess.score_threshold.car=-.inf"]))
    assert c.preprocess.score_threshold.get("car") == -math.inf
    assert load_config("ab3dmot").lifecycle.death.threshold.get("car") == -math.inf


# --------------------------------------------------------------------------- round trip

#: one override of every kind: bare over mapping, key into a mapping, key over a bare value,
#: per-class matcher, nested motion parameters, null, infinite threshold, booleans, literals,
#: a class list, offline on, an integer for a float and a float for an integer
EVERY_KIND = [
    "lifecycle.max_age=7",
    "lifecycle.max_age.car=30",
    "preprocess.score_threshold.car=0.3",
    "lifecycle.min_hit.pedestrian=2",
    "association.matcher.pedestrian=greedy",
    "association.stage2.matcher=mnn",
    "motion.params.car={q_fixed: {pos: 0.5, vel: 1, acc: 2.0e-1, yaw: 0.1, turn: 1e-2}}",
    "motion.bicycle.max_slip=null",
    "filter.dmm.scale_max=null",
    "association.low_score.enabled=true",
    "association.low_score.min_score=-.inf",
    "association.low_score.min_score.car=0.05",
    "filter.dmm.enabled=false",
    "lifecycle.score_predict.mode=minus",
    "lifecycle.score_update={default: multiply, car: parallel}",
    "classes=[car, pedestrian, bus]",
    "offline.enabled=true",
    "offline.gaps.max_gap=2.0",
    "preprocess.nms.gate_distance=4",
    "lifecycle.hits_tau=0.3333333333333333",
]


def _config(name: str) -> TrackerConfig:
    if name == "every kind":
        return load_config("easypoly", parse_overrides(EVERY_KIND))
    return load_config(name)


def _same_run(a: TrackerConfig, b: TrackerConfig) -> None:
    scene = make_scene("rt", seed=5, frames=14, objects=8)
    ra, rb = run_scene(a, scene), run_scene(b, scene)
    assert ra.num_ids == rb.num_ids
    for x, y in zip(ra.tracks, rb.tracks, strict=True):
        assert x.ids.tobytes() == y.ids.tobytes()
        for field in ("center", "size", "yaw", "velocity", "score", "label"):
            assert getattr(x.boxes, field).tobytes() == getattr(y.boxes, field).tobytes()


@pytest.mark.parametrize("name", [*preset_names(), "every kind"])
def test_saved_config_reloads_to_the_same_run(tmp_path, name):
    from easypoly.datasets.nuscenes.submission import _yaml_text

    config = _config(name)
    saved = save_config(config, tmp_path / "saved.yaml")
    assert load_config(saved) == config
    assert load_config(saved, default_base="kitti") == config
    # what `easypoly track` writes beside its output (tracks.config.yaml)
    written = _write(tmp_path / "tracks.config.yaml", _yaml_text(config.to_dict()))
    assert load_config(written) == config
    assert config_from_dict(yaml.safe_load(config_to_yaml(config))) == config
    _same_run(config, load_config(saved))
    _same_run(config, load_config(written))


def test_every_kind_of_override_took_effect():
    c = _config("every kind")
    lc = c.lifecycle
    assert lc.max_age.resolve(c.classes) == {"car": 30, "pedestrian": 7, "bus": 7}
    assert lc.min_hit.resolve(c.classes) == {"car": 1, "pedestrian": 2, "bus": 1}
    assert c.association.matcher.resolve(c.classes) == {
        "car": "dto",
        "pedestrian": "greedy",
        "bus": "dto",
    }
    assert c.association.low_score.min_score.get("bus") == -math.inf
    assert c.motion.params.root["car"]["q_fixed"]["acc"] == 0.2
    assert c.motion.bicycle.max_slip is None and c.offline.gaps.max_gap == 2
    assert np.isclose(lc.hits_tau, 1 / 3)
