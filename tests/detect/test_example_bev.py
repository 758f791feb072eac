"""The BEV detector example (examples/bev_detector): ray-caster, one training step, the field
of view and the NMS of the evaluation."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "bev_detector"


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    sys.path.insert(0, str(EXAMPLE))
    try:
        import evaluate
        import model
        import raycast
        import train
    finally:
        sys.path.remove(str(EXAMPLE))
    from easypoly.sim import simulate_world

    world = simulate_world(tmp_path_factory.mktemp("world"), scenes=1, samples=2, seed=3)
    frames = raycast.load_frames(world.dataroot, train.VERSION)
    modules = {"raycast": raycast, "model": model, "train": train, "evaluate": evaluate}
    return SimpleNamespace(**modules, frames=frames, dataroot=Path(world.dataroot))


def test_raycast_hits_boxes_and_ground(example):
    raycast, frame = example.raycast, example.frames[0]
    points, hits = raycast.raycast(frame.boxes, noise=0.0)
    assert points.shape[1] == 3 and len(points) > 1000
    assert hits.shape == (len(frame.boxes),) and hits.sum() > 0
    dist = np.linalg.norm(points - np.asarray(raycast.SENSOR, dtype=np.float32), axis=1)
    assert dist.max() < 60.0
    ground = np.abs(points[:, 2]) < 1e-3
    assert ground.any() and (~ground).sum() >= hits.sum() - 1
    # a point above the ground lies on (within a few cm of) some box's surface
    from easypoly.detect import points_in_boxes

    grown = torch.from_numpy(frame.boxes.copy())
    grown[:, 3:6] += 0.05
    inside = points_in_boxes(torch.from_numpy(points[~ground]).double(), grown)
    assert bool(inside.any(1).all())


def test_one_training_step(example):
    model, train = example.model, example.train
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    samples = [train.make_sample(f, rng) for f in example.frames]
    net = model.BEVNet(len(train.CLASS_NAMES), width=8)
    optimizer = torch.optim.SGD(net.parameters(), lr=1e-3)
    before = [p.detach().clone() for p in net.parameters()]
    losses = train.train_step(net, optimizer, samples, rng)
    assert set(losses) == {"total", "qfl", "ciou", "heading"}
    assert all(np.isfinite(v) for v in losses.values())
    assert any(not torch.equal(a, b) for a, b in zip(before, net.parameters(), strict=True))


def test_field_of_view_and_nms(example):
    model, train, evaluate, frames = example.model, example.train, example.evaluate, example.frames
    rng = np.random.default_rng(0)
    samples = [train.make_sample(f, rng) for f in frames]
    evaluate.restrict_to_view(example.dataroot, frames, samples)
    rows = json.loads((example.dataroot / train.VERSION / "sample_annotation.json").read_text())
    points = {r["token"]: r["num_lidar_pts"] + r["num_radar_pts"] for r in rows}
    for frame, s in zip(frames, samples, strict=True):
        assert s.visible.any() and not s.visible.all()
        seen = [points[t] > 0 for t in frame.tokens]
        assert seen == list(s.visible)
    torch.manual_seed(0)
    net = model.BEVNet(len(train.CLASS_NAMES), width=8).eval()
    candidates = evaluate.raw_detections(net, samples[0].points)
    for kind in evaluate.GRIDS:
        boxes, scores, labels = evaluate.apply_nms(kind, evaluate.GRIDS[kind][0], *candidates)
        assert 0 < len(scores) <= min(len(candidates[1]), evaluate.MAX_BOXES)
        assert bool((scores[:-1] >= scores[1:]).all())
        assert bool(evaluate.in_range(boxes, labels).all())
