"""The BEV detector example (examples/bev_detector): ray-caster and one training step."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "bev_detector"


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    sys.path.insert(0, str(EXAMPLE))
    try:
        import model
        import raycast
        import train
    finally:
        sys.path.remove(str(EXAMPLE))
    from easypoly.sim import simulate_world

    world = simulate_world(tmp_path_factory.mktemp("world"), scenes=1, samples=2, seed=3)
    frames = raycast.load_frames(world.dataroot, train.VERSION)
    return raycast, model, train, frames


def test_raycast_hits_boxes_and_ground(example):
    raycast, _, _, frames = example
    frame = frames[0]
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
    _, model, train, frames = example
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    samples = [train.make_sample(f, rng) for f in frames]
    net = model.BEVNet(len(train.CLASS_NAMES), width=8)
    optimizer = torch.optim.SGD(net.parameters(), lr=1e-3)
    before = [p.detach().clone() for p in net.parameters()]
    losses = train.train_step(net, optimizer, samples, rng)
    assert set(losses) == {"total", "qfl", "ciou", "heading"}
    assert all(np.isfinite(v) for v in losses.values())
    assert any(not torch.equal(a, b) for a, b in zip(before, net.parameters(), strict=True))
