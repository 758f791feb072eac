"""Config schema, presets, overrides and YAML round trip."""

from __future__ import annotations

import pytest
import yaml

from easypoly.classes import KITTI_CLASSES, NUSCENES_TRACKING_CLASSES
from easypoly.config import (
    PerClass,
    TrackerConfig,
    config_from_dict,
    config_to_yaml,
    expand_overrides,
    load_config,
    parse_overrides,
    preset_names,
    save_config,
)
from easypoly.errors import InputError

NU = NUSCENES_TRACKING_CLASSES


def resolved(per_class: PerClass, classes=NU) -> dict:
    return per_class.resolve(classes)


def test_presets_listed_and_load():
    assert {"fastpoly", "easypoly", "easypoly_lm"} <= set(preset_names())
    for name in ("fastpoly", "easypoly", "easypoly_lm"):
        assert isinstance(load_config(name), TrackerConfig)


def test_fastpoly_equals_design_baseline():
    c = load_config("fastpoly")
    assert c.classes == NU
    assert resolved(c.preprocess.score_threshold) == {
        "bicycle": 0.15,
        "bus": 0.12,
        "car": 0.16,
        "motorcycle": 0.16,
        "pedestrian": 0.19,
        "trailer": 0.13,
        "truck": 0.0,
    }
    nms = c.preprocess.nms
    assert nms.enabled and set(resolved(nms.threshold).values()) == {0.08}
    assert resolved(nms.scale) == {
        "bicycle": 1.4,
        "bus": 1.0,
        "car": 1.0,
        "motorcycle": 1.0,
        "pedestrian": 1.1,
        "trailer": 1.0,
        "truck": 1.0,
    }
    assert resolved(nms.metric) == {
        "bicycle": "a_giou_bev",
        "bus": "a_giou_bev",
        "car": "iou_bev",
        "motorcycle": "iou_bev",
        "pedestrian": "a_giou_bev",
        "trailer": "iou_bev",
        "truck": "a_giou_bev",
    }
    assert nms.gate_distance == 5.0
    s1, s2 = c.association.stage1, c.association.stage2
    assert c.association.matcher == "hungarian"
    assert resolved(s1.metric) == {**dict.fromkeys(NU, "a_giou_3d"), "bus": "a_giou_bev"}
    assert resolved(s1.threshold) == {
        "bicycle": 1.62,
        "bus": 1.16,
        "car": 1.21,
        "motorcycle": 1.6,
        "pedestrian": 1.78,
        "trailer": 1.16,
        "truck": 1.22,
    }
    assert s1.gate_distance == 3.0
    assert s2.enabled and set(resolved(s2.metric).values()) == {"a_giou_bev"}
    assert set(resolved(s2.threshold).values()) == {1.0}
    assert resolved(c.motion.model) == {
        "bicycle": "bicycle",
        "bus": "ctra",
        "car": "ctra",
        "motorcycle": "bicycle",
        "pedestrian": "ctra",
        "trailer": "cv",
        "truck": "ctra",
    }
    assert (c.motion.bicycle.wheelbase_ratio, c.motion.bicycle.rear_ratio) == (0.8, 0.5)
    assert resolved(c.filter.size.mode) == {**dict.fromkeys(NU, "median"), "pedestrian": "mean"}
    assert set(resolved(c.filter.size.window).values()) == {3}
    assert not c.filter.dmm.enabled
    lc = c.lifecycle
    assert resolved(lc.max_age) == {
        "bicycle": 10,
        "bus": 10,
        "car": 15,
        "motorcycle": 20,
        "pedestrian": 10,
        "trailer": 10,
        "truck": 20,
    }
    assert lc.min_hit == 1 and lc.punish_num == 1
    assert lc.score_predict.mode == "multiply"
    assert resolved(lc.score_predict.decay) == {
        "bicycle": 0.14,
        "bus": 0.3,
        "car": 0.52,
        "motorcycle": 0.56,
        "pedestrian": 0.56,
        "trailer": 0.52,
        "truck": 0.22,
    }
    assert lc.score_update == "parallel" and lc.death.mode == "average"
    assert resolved(lc.death.threshold) == {
        "bicycle": 0.04,
        "bus": 0.08,
        "car": 0.04,
        "motorcycle": 0.04,
        "pedestrian": 0.1,
        "trailer": 0.04,
        "truck": 0.04,
    }


def test_easypoly_equals_paper():
    c = load_config("easypoly")
    assert c.association.matcher == "dto" and c.filter.dmm.enabled
    assert resolved(c.preprocess.score_threshold) == {
        "bicycle": 0.14,
        "car": 0.16,
        "motorcycle": 0.16,
        "bus": 0.12,
        "trailer": 0.13,
        "truck": 0.0,
        "pedestrian": 0.13,
    }
    assert set(resolved(c.preprocess.nms.threshold).values()) == {0.08}
    scaled = {k for k, v in resolved(c.preprocess.nms.scale).items() if v != 1.0}
    assert scaled == {"bicycle"}  # Fast-Poly also scales pedestrians (1.1): a free parameter
    paper_decay = resolved(load_config("fastpoly+easypoly_lm").lifecycle.score_predict.decay)
    assert paper_decay == {
        "pedestrian": 0.18,
        "car": 0.26,
        "truck": 0.28,
        "motorcycle": 0.28,
        "trailer": 0.22,
        "bicycle": 0.24,
        "bus": 0.24,
    }
    # the paper's rates, but a missed pedestrian decays at Fast-Poly's 0.56 (a free choice)
    assert resolved(c.lifecycle.score_predict.decay) == {**paper_decay, "pedestrian": 0.56}
    assert set(resolved(c.lifecycle.max_age).values()) == {20}
    assert (c.motion.bicycle.wheelbase_ratio, c.motion.bicycle.rear_ratio) == (0.6, 0.3)
    dmm = c.filter.dmm
    assert (dmm.r_decrease, dmm.r_increase, dmm.r_low, dmm.r_high) == (0.9, 1.1, 1.0, 5.0)
    assert (dmm.q_decrease, dmm.q_increase, dmm.q_low, dmm.q_high) == (0.9, 1.1, 1.0, 10.0)
    # the metrics and rules are the baseline's; thresholds, noise levels, the scale clamp and
    # punish_num are free parameters the paper does not give (tuned in the preset)
    base = load_config("fastpoly")
    assert c.association.stage1.metric == base.association.stage1.metric
    assert c.association.stage2.metric == base.association.stage2.metric
    assert c.lifecycle.death.mode == base.lifecycle.death.mode
    # the baseline's motion models, but cars and bicycles at constant acceleration and
    # pedestrians at constant velocity (additions)
    assert resolved(c.motion.model) == {
        **resolved(base.motion.model),
        "car": "ca",
        "bicycle": "ca",
        "pedestrian": "cv",
    }


def test_ablation_chain_ends_at_easypoly():
    dto = {"association.matcher": "dto"}
    dmm = {**dto, "filter.dmm.enabled": True}
    os_, plus_dto = load_config("fastpoly"), load_config("fastpoly", dto)
    plus_dmm, plus_lm = load_config("fastpoly", dmm), load_config("fastpoly+easypoly_lm", dmm)
    assert os_.association.matcher == "hungarian" and plus_dto.association.matcher == "dto"
    assert plus_dto.filter == os_.filter and plus_dmm.filter.dmm.enabled
    assert plus_dmm.lifecycle == os_.lifecycle
    # easypoly = that chain plus its tuned free parameters and its additions
    easy, base = load_config("easypoly"), os_
    free = easy.model_copy(
        update={
            "preprocess": easy.preprocess.model_copy(
                update={
                    "nms": easy.preprocess.nms.model_copy(
                        update={"scale": base.preprocess.nms.scale}
                    )
                }
            ),
            "motion": easy.motion.model_copy(
                update={"params": base.motion.params, "model": base.motion.model}
            ),
            "association": easy.association.model_copy(
                update={
                    "stage1": base.association.stage1,
                    "stage2": base.association.stage2,
                    "low_score": base.association.low_score,
                }
            ),
            "lifecycle": easy.lifecycle.model_copy(
                update={
                    "death": base.lifecycle.death,
                    "punish_num": base.lifecycle.punish_num,
                    "score_update": base.lifecycle.score_update,
                    "hits_tau": base.lifecycle.hits_tau,
                    "score_predict": plus_lm.lifecycle.score_predict,
                }
            ),
            "filter": easy.filter.model_copy(
                update={
                    "dmm": easy.filter.dmm.model_copy(
                        update={
                            "scale_min": plus_lm.filter.dmm.scale_min,
                            "scale_max": plus_lm.filter.dmm.scale_max,
                            "weight_floor": plus_lm.filter.dmm.weight_floor,
                        }
                    ),
                    "flip_heading": plus_lm.filter.flip_heading,
                }
            ),
        }
    )
    assert free == plus_lm
    # and each module can be switched off again from easypoly by one field
    no_dto = load_config("easypoly", {"association.matcher": "hungarian"})
    assert no_dto.association.matcher == "hungarian" and no_dto.filter.dmm.enabled


def test_unknown_keys_are_named():
    with pytest.raises(InputError, match=r"association\.stage1\.thresold: unknown key 'thresold'"):
        load_config("fastpoly", {"association.stage1.thresold": 1.0})
    with pytest.raises(InputError, match=r"unknown key 'colour'"):
        config_from_dict({"colour": "red"})
    with pytest.raises(InputError, match=r"lifecycle\.max_age: .*unknown class 'carr'"):
        load_config("fastpoly", {"lifecycle.max_age.carr": 3})
    with pytest.raises(InputError, match=r"association\.matcher: .*unknown matcher 'auction'"):
        load_config("fastpoly", {"association.matcher": "auction"})


def test_value_errors_are_named():
    with pytest.raises(InputError, match=r"lifecycle\.max_age\.car"):
        load_config("fastpoly", {"lifecycle.max_age.car": 0})
    with pytest.raises(InputError, match=r"lifecycle\.min_hit"):
        load_config("fastpoly", {"lifecycle.min_hit": 0})
    with pytest.raises(InputError, match=r"r_low \(6.0\) must not exceed r_high"):
        load_config("fastpoly", {"filter.dmm.r_low": 6.0})
    with pytest.raises(InputError, match=r"nms\.metric\.car: .*unknown similarity metric 'iou'"):
        load_config("fastpoly", {"preprocess.nms.metric.car": "iou"})
    with pytest.raises(InputError, match=r"motion\.model\.bus: .*unknown motion model 'ukf'"):
        load_config("fastpoly", {"motion.model.bus": "ukf"})
    with pytest.raises(InputError, match=r"ctra has no parameter\(s\) wheel"):
        load_config("fastpoly", {"motion.params.car": {"wheel": 1.0}})


def test_frozen_and_missing_class_value():
    c = load_config("fastpoly")
    with pytest.raises(ValueError, match="frozen"):
        c.association.matcher = "greedy"
    # a per-class field without a default must cover every configured class (presets always
    # sit on the code defaults, so this only bites when the schema is used directly)
    with pytest.raises(ValueError, match=r"lifecycle\.max_age has no value for cyclist"):
        TrackerConfig.model_validate(
            {"classes": ["car", "cyclist"], "lifecycle": {"max_age": {"car": 3}}}
        )


def test_overrides_dotted_and_scalar_replaces_mapping():
    c = load_config("fastpoly", {"lifecycle.max_age": 7})  # a scalar replaces the mapping
    assert resolved(c.lifecycle.max_age) == dict.fromkeys(NU, 7)
    c = load_config("fastpoly", {"lifecycle.max_age.car": 30})  # a key merges into it
    assert resolved(c.lifecycle.max_age) == {
        "bicycle": 10,
        "bus": 10,
        "car": 30,
        "motorcycle": 20,
        "pedestrian": 10,
        "trailer": 10,
        "truck": 20,
    }
    c = load_config("fastpoly", {"association.stage2.enabled": False, "lifecycle.min_hit": 2})
    assert not c.association.stage2.enabled and c.lifecycle.min_hit == 2
    assert expand_overrides({"a.b": 1, "a.c": 2}) == {"a": {"b": 1, "c": 2}}
    with pytest.raises(InputError, match="invalid override key"):
        expand_overrides({"a..b": 1})
    assert parse_overrides(["lifecycle.min_hit=3", "filter.dmm.enabled=true", "x=[1, 2]"]) == {
        "lifecycle.min_hit": 3,
        "filter.dmm.enabled": True,
        "x": [1, 2],
    }
    with pytest.raises(InputError, match="key=value"):
        parse_overrides(["novalue"])


def test_yaml_round_trip(tmp_path):
    for name in ("fastpoly", "easypoly"):
        c = load_config(name, {"lifecycle.max_age.car": 31})
        path = save_config(c, tmp_path / f"{name}.yaml")
        assert load_config(path) == c
        assert load_config(str(path)) == c
        assert yaml.safe_load(config_to_yaml(c)) == c.to_dict()
        assert config_from_dict(c.to_dict()) == c


def test_yaml_file_with_base_and_errors(tmp_path):
    run = tmp_path / "run.yaml"
    run.write_text("base: easypoly\nassociation:\n  matcher: greedy\n")
    c = load_config(run)
    assert c.association.matcher == "greedy" and c.filter.dmm.enabled
    child = tmp_path / "sub" / "child.yaml"
    child.parent.mkdir()
    child.write_text("base: ../run.yaml\nlifecycle: {punish_num: 0}\n")
    assert load_config(child).lifecycle.punish_num == 0
    assert load_config(child).association.matcher == "greedy"
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing\n")
    with pytest.raises(InputError, match=r"empty\.yaml is empty"):
        load_config(empty)
    with pytest.raises(InputError, match="unknown config preset 'nope'; presets: "):
        load_config("nope")
    with pytest.raises(InputError, match="config file not found"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(InputError, match=r"(?s)run\.yaml.*unknown key 'extra'"):
        (tmp_path / "e.yaml").write_text("base: run.yaml\nextra: 1\n")
        load_config(tmp_path / "e.yaml")


@pytest.mark.parametrize(
    "text, message",
    [
        ("base: bad.yaml\n", "cycle"),
        ("lifecycle: [1, 2\n", "cannot read config"),
        ("3\n", "mapping at the top level"),
    ],
)
def test_invalid_yaml_file(tmp_path, text, message):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(InputError, match=message):
        load_config(bad)


def test_kitti_style_config_is_expressible():
    c = config_from_dict(
        {
            "classes": list(KITTI_CLASSES),
            "preprocess": {
                "score_threshold": {"car": -1.5, "pedestrian": -2.0, "cyclist": -2.0},
                "score_transform": "none",
            },
            "motion": {"measure_velocity": False, "model": {"default": "cv", "cyclist": "bicycle"}},
            "lifecycle": {"min_hit": 3, "max_age": {"default": 4, "cyclist": 6}},
        }
    )
    assert c.classes == KITTI_CLASSES
    assert resolved(c.preprocess.score_threshold, KITTI_CLASSES) == {
        "car": -1.5,
        "pedestrian": -2.0,
        "cyclist": -2.0,
    }
    model, kwargs = c.motion.model_kwargs("cyclist")
    assert model == "bicycle" and kwargs["measure_velocity"] is False
    assert c.lifecycle.params("cyclist").max_age == 6
    assert c.lifecycle.params("car").min_hit == 3
    assert config_from_dict({"preprocess": {"score_transform": "sigmoid"}}).preprocess


def test_components_from_config():
    from easypoly.motion import make_model

    c = load_config("easypoly")
    for name in c.classes:
        model, kwargs = c.motion.model_kwargs(name)
        assert make_model(model, **kwargs).name == model
    moto = make_model(
        *c.motion.model_kwargs("motorcycle")[:1], **c.motion.model_kwargs("motorcycle")[1]
    )
    assert (moto.wheelbase_ratio, moto.rear_ratio) == (0.6, 0.3)
    p = c.lifecycle.params("pedestrian")
    assert (p.max_age, p.decay, p.death_threshold) == (20, 0.56, 0.14)
    c = load_config(
        "fastpoly", {"motion.params.car": {"jerk_std": 3.0}, "motion.params.default.pos_std": 0.7}
    )
    assert c.motion.build("car").pos_std == 0.7 and c.motion.build("bus").pos_std == 0.7
    assert (
        make_model(*c.motion.model_kwargs("car")[:1], **c.motion.model_kwargs("car")[1]).jerk_std
        == 3.0
    )


def test_per_class_type():
    p = PerClass[float].model_validate({"default": 1.0, "car": 2.0})
    assert p.get("car") == 2.0 and p.get("bus") == 1.0 and p.has("cyclist")
    q = PerClass[float].model_validate(0.5)
    assert q.root == {"default": 0.5}
    r = PerClass[float].model_validate({"car": 2.0})
    assert not r.has("bus")
    with pytest.raises(KeyError, match="no value for class 'bus'"):
        r.get("bus")


def test_builders_mirror_components():
    from easypoly.filters import AdaptiveNoise, SizeFilter
    from easypoly.preprocess import NMS, ScoreFilter

    c = load_config("easypoly")
    sf = c.preprocess.score_filter(c.classes)
    assert isinstance(sf, ScoreFilter) and sf.thresholds["pedestrian"] == 0.13
    nms = c.preprocess.nms_filter(c.classes)
    assert isinstance(nms, NMS) and nms.max_dist == 5.0 and nms.scale["bicycle"] == 1.4
    assert nms.metric["car"] == "iou_bev" and nms.threshold["bus"] == 0.08
    assert (
        load_config("easypoly", {"preprocess.nms.enabled": False}).preprocess.nms_filter(c.classes)
        is None
    )
    tf = c.filter.track_filter(c.motion.build("car"))
    clamp = AdaptiveNoise(scale_min=c.filter.dmm.scale_min, scale_max=c.filter.dmm.scale_max)
    # Fast-Poly's fixed noise with DMM on top, and the heading flip and CA (additions)
    assert tf.confidence_weighting and tf.adaptive == clamp and tf.flip_heading
    assert tf.weight_floor == 0.75 and tf.model.name == "ca"
    assert dict(tf.model.r_fixed) == {"pos": 3.5, "vel": 3.5, "yaw": 3.5}
    off = load_config("fastpoly").filter.track_filter(c.motion.build("car"))
    assert not off.confidence_weighting and off.adaptive is None
    only_weights = load_config("easypoly", {"filter.dmm.adaptive_noise": False})
    tf = only_weights.filter.track_filter(c.motion.build("car"))
    assert tf.confidence_weighting and tf.adaptive is None
    assert c.filter.size_filter("pedestrian") == SizeFilter(window=3, mode="mean")
    assert c.motion.build("trailer").name == "cv"
    assert c.motion.build("motorcycle").wheelbase_ratio == 0.6


def test_config_pickles_in_a_fresh_process(tmp_path):
    """Process executors send configs to workers: they must unpickle in a new interpreter."""
    import pickle
    import subprocess
    import sys

    c = load_config("easypoly", {"lifecycle.max_age.car": 33})
    assert pickle.loads(pickle.dumps(c)) == c
    path = tmp_path / "cfg.pkl"
    path.write_bytes(pickle.dumps(c))
    code = (
        "import pickle, sys; c = pickle.load(open(sys.argv[1], 'rb'));"
        "print(c.lifecycle.max_age.get('car'), c.association.matcher)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == ["33", "dto"]
