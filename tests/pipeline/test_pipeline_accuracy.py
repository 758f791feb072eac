"""End to end on small simulated worlds: easypoly > fastpoly > tracking-free output.

Six consecutive seeds (the easypoly preset's free parameters were chosen on the KITTI train
levels and the synthetic seed-10 world), 4 scenes x 40 samples each, fast evaluator (equal to
the devkit). easypoly is never clearly below fastpoly on a seed and above it on average (seen:
gains +0.060, +0.042, +0.043, +0.010, 0.000, +0.036; mean +0.032); identity switches are
compared summed over the seeds, since a 4-scene world has only 15-45 of them.
"""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.commands.track import scene_inputs
from easypoly.config import load_config
from easypoly.datasets.nuscenes import load_split, read_detections, write_submission
from easypoly.pipeline.executors import run_scenes
from easypoly.pipeline.scene import assign_global_ids
from easypoly.sim import simulate_world
from easypoly.tracks import TrackBoxes

evaluate_fast = pytest.importorskip("easypoly.eval.nuscenes.fast").evaluate_fast

SEEDS = (30, 31, 32, 33, 34, 35)


def _metrics(world, split, tracks, path) -> dict:
    write_submission(path, split, tracks)
    return evaluate_fast(world.dataroot, world.version, world.split, path)


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {"none": [], "fastpoly": [], "easypoly": []}
    configs = {preset: load_config(preset) for preset in ("fastpoly", "easypoly")}
    for seed in SEEDS:
        tmp = tmp_path_factory.mktemp(f"acc{seed}")
        world = simulate_world(tmp / "world", scenes=4, samples=40, seed=seed)
        split = load_split(world.dataroot, world.version, world.split)
        detections = read_detections(world.detections_path, split)
        ids = iter(range(10**9))
        untracked = {
            token: TrackBoxes(boxes, np.array([next(ids) for _ in range(len(boxes))], np.int64))
            for token, boxes in detections.by_sample.items()
        }
        out["none"].append(_metrics(world, split, untracked, tmp / "none.json"))
        scenes = scene_inputs(split, detections)
        for preset, config in configs.items():
            tracks = assign_global_ids(run_scenes(config, scenes))
            out[preset].append(_metrics(world, split, tracks, tmp / f"{preset}.json"))
    return out


def test_both_presets_far_above_tracking_free_output(results):
    for k in range(len(SEEDS)):
        base = results["none"][k]["amota"]
        for preset in ("fastpoly", "easypoly"):
            assert results[preset][k]["amota"] > base + 0.3, (SEEDS[k], preset, base)


def test_easypoly_beats_fastpoly_in_amota_and_ids(results):
    easy = [m["amota"] for m in results["easypoly"]]
    fast = [m["amota"] for m in results["fastpoly"]]
    assert all(e > f - 0.005 for e, f in zip(easy, fast, strict=True)), (easy, fast)
    assert np.mean(easy) > np.mean(fast) + 0.02, (easy, fast)
    ids_easy = sum(m["ids"] for m in results["easypoly"])
    ids_fast = sum(m["ids"] for m in results["fastpoly"])
    assert ids_easy < ids_fast, (ids_easy, ids_fast)
