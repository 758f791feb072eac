"""run_scene is pure and deterministic; assign_global_ids gives unique, order-defined ids."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from easypoly.classes import CLASS_ID
from easypoly.config import load_config
from easypoly.pipeline.scene import (
    SceneInput,
    assign_global_ids,
    run_scene,
    warm_up,
    warm_up_scene,
)
from easypoly.tracker import Tracker


def same_tracks(a, b) -> bool:
    return all(
        np.array_equal(x.ids, y.ids)
        and all(
            np.array_equal(getattr(x.boxes, f), getattr(y.boxes, f))
            for f in ("center", "size", "yaw", "velocity", "score", "label")
        )
        for x, y in zip(a.tracks, b.tracks, strict=True)
    )


def test_run_scene_matches_the_tracker_and_is_deterministic(scenes):
    config = load_config("easypoly")
    scene = scenes[0]
    first = run_scene(config, scene)
    again = run_scene(config.to_dict(), pickle.loads(pickle.dumps(scene)))
    assert same_tracks(first, again)
    tracker = Tracker(config)
    for t, frame, out in zip(scene.timestamps, scene.frames, first.tracks, strict=True):
        expected = tracker.step(float(t), frame)
        np.testing.assert_array_equal(expected.ids, out.ids)
    assert first.num_ids == tracker.num_ids_issued
    assert first.sample_tokens == scene.sample_tokens
    assert pickle.loads(pickle.dumps(first)).num_ids == first.num_ids


def test_global_ids_are_unique_and_offset_by_scene_order(scenes):
    config = load_config("easypoly")
    results = [run_scene(config, s) for s in scenes]
    merged = assign_global_ids(results)
    assert list(merged) == [t for r in results for t in r.sample_tokens]
    per_scene = [
        set(np.concatenate([merged[t].ids for t in r.sample_tokens]).tolist()) for r in results
    ]
    offset = 0
    for ids, result in zip(per_scene, results, strict=True):
        assert all(offset <= i < offset + result.num_ids for i in ids)
        offset += result.num_ids
    for frame in merged.values():
        assert len(np.unique(frame.ids)) == len(frame.ids)


def test_duplicate_tokens_and_bad_shapes_are_rejected(scenes):
    config = load_config("easypoly")
    result = run_scene(config, scenes[0])
    with pytest.raises(ValueError, match="appears in two scenes"):
        assign_global_ids([result, result])
    with pytest.raises(ValueError, match="sample tokens"):
        SceneInput("bad", ("a", "b"), np.zeros(3), scenes[0].frames[:2])


@pytest.mark.parametrize("preset", ["easypoly", "fastpoly", "kitti"])
def test_warm_up_scene_tracks_every_class(preset):
    """The made-up warm-up scene gives tracks of every tracked class (so every stage and filter
    group runs) and passes low-score boxes too; warm_up on it changes no later result."""
    config = load_config(preset)
    scene = warm_up_scene(config)
    assert any((f.score < 0.05).any() for f in scene.frames)
    result = run_scene(config, scene)
    labels = set(np.concatenate([t.boxes.label for t in result.tracks]).tolist())
    assert labels == {CLASS_ID[c] for c in config.classes}
    assert warm_up(config) >= 0.0
    assert same_tracks(run_scene(config, scene), result)
