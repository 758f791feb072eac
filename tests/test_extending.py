"""docs/extending.md: its examples run, and the user's metric, matcher and motion model are the
ones a tracking run uses; motion-model registration and installed plugins."""

from __future__ import annotations

import csv
import logging
import re
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from easypoly import plugins
from easypoly.association import MATCHERS
from easypoly.config import config_from_dict, load_config
from easypoly.filters import TrackFilter
from easypoly.geometry import METRICS
from easypoly.motion import CV, MOTION_MODELS, MotionModel, make_model, register_motion_model

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


@pytest.fixture
def registries():
    """The registries as they were before the test, restored after it."""
    saved = [(r, dict(r)) for r in (METRICS, MATCHERS, MOTION_MODELS)]
    yield
    for registry, content in saved:
        registry.clear()
        registry.update(content)
    plugins.load_plugins.cache_clear()


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)


def test_doc_examples_plug_into_a_tracking_run(registries, tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    *setup, run = _blocks()
    ns: dict = {}
    for block in setup:
        exec(compile(block, str(DOC), "exec"), ns)
    calls = {"metric": 0, "matcher": 0, "model": 0}

    def counted(key, fn):
        def wrapper(*args, **kwargs):
            calls[key] += 1
            return fn(*args, **kwargs)

        return wrapper

    metric = METRICS["d_manhattan"]
    METRICS["d_manhattan"] = replace(metric, numpy_pairs=counted("metric", metric.numpy_pairs))
    MATCHERS["first_come"] = counted("matcher", MATCHERS["first_come"])
    model = ns["DampedCV"]
    monkeypatch.setattr(model, "f_and_F", counted("model", model.f_and_F))
    with caplog.at_level(logging.INFO, logger="easypoly.filters.adaptive"):
        exec(compile(run, str(DOC), "exec"), ns)
    assert min(calls.values()) > 0, calls
    assert any("DampedCV" in r.getMessage() and "numpy" in r.getMessage() for r in caplog.records)
    tracks = list(csv.reader(open("my_tracks.csv")))
    # two cars, each followed by one track over all 20 frames
    assert len(tracks) == 40
    assert sorted({row[1] for row in tracks}) == ["0", "1"]
    # the same run with CV instead differs
    plain = ns["config"].to_dict()
    plain["motion"]["model"] = "cv"
    plain["motion"]["params"]["default"].pop("tau")
    (cv,) = ns["run_scenes"](config_from_dict(plain), [ns["read_scene"]("my_detections.csv")])
    damped = ns["result"].tracks[-1].boxes.center
    assert not np.allclose(damped, cv.tracks[-1].boxes.center)


@dataclass(frozen=True)
class _LikeCV(CV):
    """A CV subclass keeping CV's name."""


def test_registered_model_is_accepted_by_config_and_runs_on_numpy(registries):
    register_motion_model("like_cv", _LikeCV)
    config = load_config("easypoly", {"motion.model": {"default": "ctra", "car": "like_cv"}})
    assert isinstance(config.motion.build("car"), _LikeCV)
    assert type(config.motion.build("bus")).__name__ == "CTRA"
    # a subclass never takes the built-in model's kernel, even under the same name
    assert TrackFilter(make_model("like_cv"))._spec is None
    assert TrackFilter(CV())._spec is not None
    with pytest.raises(ValueError, match="no numba kernel"):
        TrackFilter(_LikeCV(), use_numba=True)
    with pytest.raises(ValueError, match="no parameter"):
        load_config("easypoly", {"motion.model": "like_cv", "motion.params": {"car": {"x": 1}}})


def test_register_motion_model_refuses_bad_names_and_classes(registries):
    with pytest.raises(ValueError, match="already registered"):
        register_motion_model("cv", _LikeCV)
    with pytest.raises(ValueError, match="lower case"):
        register_motion_model("LikeCV", _LikeCV)
    with pytest.raises(TypeError, match="MotionModel subclass"):
        register_motion_model("not_a_model", dict)
    assert issubclass(_LikeCV, MotionModel)


def test_installed_plugin_is_loaded_for_an_unknown_name(registries, tmp_path, monkeypatch):
    (tmp_path / "my_plugin.py").write_text(
        "from easypoly.association import hungarian, register_matcher\n"
        "register_matcher('plugin_hungarian', hungarian)\n"
    )
    info = tmp_path / "my_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[easypoly.plugins]\nmine = my_plugin\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "my_plugin", raising=False)
    plugins.load_plugins.cache_clear()
    load_config("easypoly")  # built-in names only: no plugin loaded
    assert "my_plugin" not in sys.modules
    config = load_config("easypoly", {"association.matcher": "plugin_hungarian"})
    assert config.association.matcher == "plugin_hungarian"
    assert plugins.load_plugins() == ("mine",)
