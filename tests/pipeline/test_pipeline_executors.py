"""Serial, process-pool and Ray executors give identical results; errors name the scene."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scenes import make_scene

from easypoly.classes import class_id
from easypoly.config import config_from_dict, load_config
from easypoly.errors import EasyPolyError
from easypoly.pipeline.chunks import _chunks
from easypoly.pipeline.executors import SceneError, run_scenes
from easypoly.pipeline.scene import SceneInput, assign_global_ids


def canonical(results) -> str:
    """Every box and id of the merged output, as text (bitwise float repr)."""
    merged = assign_global_ids(results)
    return json.dumps(
        {
            token: [frame.ids.tolist()]
            + [getattr(frame.boxes, f).tobytes().hex() for f in ("center", "size", "yaw",
                                                                 "velocity", "score", "label")]
            for token, frame in merged.items()
        }
    )  # fmt: skip


def broken_scene() -> SceneInput:
    good = make_scene("scene-broken", seed=99, frames=4)
    times = good.timestamps.copy()
    times[2] = times[1]  # not increasing: the tracker refuses it
    return SceneInput(good.name, good.sample_tokens, times, good.frames)


def test_chunks_keep_order_and_cover_everything(scenes):
    for parts in (1, 2, 4, 100):
        chunks = _chunks(scenes, parts)
        assert [s.name for c in chunks for s in c] == [s.name for s in scenes]
        assert len(chunks) == min(parts, len(scenes))


def test_process_pool_output_identical_to_serial(scenes):
    config = load_config("easypoly")
    serial = run_scenes(config, scenes, engine="serial")
    pooled = run_scenes(config, scenes, engine="process", workers=2)
    assert [r.name for r in pooled] == [s.name for s in scenes]
    assert canonical(pooled) == canonical(serial)


@pytest.mark.parametrize("engine", ["serial", "process"])
def test_worker_errors_name_the_scene(scenes, engine):
    config = load_config("easypoly")
    with pytest.raises(SceneError, match="scene scene-broken: InputError: timestamps") as info:
        run_scenes(config, [scenes[0], broken_scene(), scenes[1]], engine=engine, workers=2)
    assert info.value.scene == "scene-broken"
    assert "Traceback" in info.value.worker_traceback


def test_bad_engine_and_workers():
    config = load_config("easypoly")
    with pytest.raises(EasyPolyError, match="unknown engine"):
        run_scenes(config, [], engine="threads")
    with pytest.raises(EasyPolyError, match="at least 1"):
        run_scenes(config, [], engine="process", workers=0)
    assert run_scenes(config, [], engine="process") == []


def test_ray_output_identical_to_serial_and_errors_name_the_scene(scenes):
    ray = pytest.importorskip("ray", reason="the optional 'ray' extra is not installed")
    config = load_config("easypoly")
    serial = run_scenes(config, scenes, engine="serial")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_scenes(config, scenes, engine="ray", workers=3)
        assert canonical(remote) == canonical(serial)
        with pytest.raises(SceneError, match="scene scene-broken: InputError") as info:
            run_scenes(config, [scenes[0], broken_scene()], engine="ray")
        assert info.value.scene == "scene-broken"
        # a class new to the vocabulary: the workers register it from the config they receive
        # and give it the driver's id
        renamed = config_from_dict({"classes": ["automobile", "pedestrian"]})
        car, automobile = class_id("car"), class_id("automobile")
        relabelled = [
            SceneInput(s.name, s.sample_tokens, s.timestamps, tuple(
                b.replace(label=np.where(b.label == car, automobile, b.label)) for b in s.frames
            ))
            for s in scenes
        ]  # fmt: skip
        serial = run_scenes(renamed, relabelled, engine="serial")
        assert any(automobile in f.boxes.label for r in serial for f in r.tracks)
        remote = run_scenes(renamed, relabelled, engine="ray", workers=2)
        assert canonical(remote) == canonical(serial)
    finally:
        ray.shutdown()


def test_results_do_not_depend_on_chunking(scenes):
    config = load_config("fastpoly")
    one = run_scenes(config, scenes, engine="process", workers=1)
    three = run_scenes(config, scenes, engine="process", workers=3)
    assert canonical(one) == canonical(three)
    assert [r.name for r in one] == [r.name for r in three]
