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

from easypoly import _numba, plugins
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


def _setup(ns: dict) -> str:
    """Runs the doc's examples but the last in ``ns`` (in the current folder); returns the
    last (the tracking run)."""
    *setup, run = _blocks()
    # numba caches the example's kernels next to their source file: a copy here, not docs/
    source = Path("extending_examples.py").resolve()
    source.write_text("".join(setup))
    for block in setup:
        exec(compile(block, str(source), "exec"), ns)
    return run


def _kernel_calls(cls: type) -> int:
    """How many of the filters' predict / update kernels bound to ``cls`` ran (first calls)."""
    prefixes = (f"predict_kernel_{cls.__name__}_", f"update_kernel_{cls.__name__}_")
    return sum(name.startswith(prefixes) for name in _numba.compile_seconds)


def test_doc_examples_plug_into_a_tracking_run(registries, tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(_numba, "compile_seconds", {})
    ns: dict = {}
    run = _setup(ns)
    calls = {"metric": 0, "matcher": 0}

    def counted(key, fn):
        def wrapper(*args, **kwargs):
            calls[key] += 1
            return fn(*args, **kwargs)

        return wrapper

    metric = METRICS["d_manhattan"]
    METRICS["d_manhattan"] = replace(metric, numpy_pairs=counted("metric", metric.numpy_pairs))
    MATCHERS["first_come"] = counted("matcher", MATCHERS["first_come"])
    fast = ns["FastDampedCV"]
    with caplog.at_level(logging.INFO, logger="easypoly.filters.adaptive"):
        exec(compile(run, str(DOC), "exec"), ns)
    assert min(calls.values()) > 0, calls
    # the model with kernels ran on the numba path (where numba is installed)
    assert _kernel_calls(fast) == (2 if _numba.enabled() else 0)
    assert not any("DampedCV" in r.getMessage() for r in caplog.records)
    tracks = list(csv.reader(open("my_tracks.csv")))
    # two cars and the e-scooter (a class new to the vocabulary), each followed by one track
    # over all 20 frames
    assert len(tracks) == 60
    assert {(row[1], row[2]) for row in tracks} == {("0", "car"), ("1", "car"), ("2", "e_scooter")}
    fast_tracks = ns["result"].tracks
    config = ns["config"].to_dict()
    scene = ns["read_scene"]("my_detections.csv")

    def rerun(model):
        config["motion"]["model"] = model
        (result,) = ns["run_scenes"](config_from_dict(config), [scene])
        return result.tracks

    # DampedCV, without kernels, runs on numpy (logged) and gives the same tracks
    with caplog.at_level(logging.INFO, logger="easypoly.filters.adaptive"):
        slow_tracks = rerun("damped_cv")
    assert any("DampedCV" in r.getMessage() and "numpy" in r.getMessage() for r in caplog.records)
    assert len(slow_tracks) == len(fast_tracks)
    for slow, quick in zip(slow_tracks, fast_tracks, strict=True):
        np.testing.assert_array_equal(slow.ids, quick.ids)
        np.testing.assert_allclose(slow.boxes.center, quick.boxes.center, rtol=0, atol=1e-9)
    # the same run with CV instead differs
    config["motion"]["params"]["default"].pop("tau")
    cv_tracks = rerun("cv")
    assert not np.allclose(cv_tracks[-1].boxes.center, fast_tracks[-1].boxes.center)


@pytest.mark.parametrize("measure_velocity", [True, False])
def test_doc_model_kernels_agree_with_its_numpy_methods(
    registries, tmp_path, monkeypatch, measure_velocity
):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    _setup(ns)
    fast = ns["FastDampedCV"](tau=1.5, measure_velocity=measure_velocity)
    numba_filter = TrackFilter(fast, use_numba=True)  # plain Python kernels without numba
    numpy_filter = TrackFilter(fast, use_numba=False)
    assert numba_filter._spec is not None
    # DampedCV itself (kernels are not inherited) has none: numpy only
    assert TrackFilter(ns["DampedCV"]())._spec is None
    with pytest.raises(ValueError, match="no numba kernel"):
        TrackFilter(ns["DampedCV"](), use_numba=True)
    rng = np.random.default_rng(3)
    n = 6
    box = np.zeros((n, 7))
    box[:, :2] = rng.normal(scale=20, size=(n, 2))
    box[:, 3:6] = rng.uniform(0.5, 5, size=(n, 3))
    box[:, 6] = rng.uniform(-np.pi, np.pi, size=n)
    velocity = rng.normal(scale=5, size=(n, 2))
    states = [f.init(box, velocity) for f in (numba_filter, numpy_filter)]
    for _ in range(5):
        dt = rng.uniform(0.05, 0.6, size=n)
        z = fast.h(states[1][0]) + rng.normal(scale=0.3, size=(n, fast.meas_dim))
        score = rng.uniform(0.2, 1.0, size=n)
        out = []
        for f, (x, P, q, r) in zip((numba_filter, numpy_filter), states, strict=True):
            x, P, q = f.predict(x, P, dt, q)
            res, r = f.update(x, P, z, score, r)
            out.append((res.x, res.P, q, r))
        for a, b in zip(*out, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
        states = out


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
