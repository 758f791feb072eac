"""Train the demonstration BEV detector on LiDAR ray-cast from a simulated world (CPU minutes).

    python examples/bev_detector/train.py --out runs/bev_detector

Simulates ``--scenes`` training scenes (``<out>/world_train``), ray-casts every key frame, and
trains :class:`model.BEVNet` with :func:`model.detection_loss` (QFL + rotated CIoU) under a
random flip (:func:`easypoly.detect.flip`) until ``--epochs`` or the ``--minutes`` budget runs
out (checked after each epoch). Logs the mean losses per epoch; writes ``<out>/model.pt``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from model import RANGE, BEVNet, detection_loss, rasterize
from raycast import CLASS_NAMES, Frame, load_frames, raycast

from easypoly.detect import LidarSample, flip
from easypoly.sim import simulate_world

VERSION = "v1.0-synth"
SPLIT = "synth_val"
MIN_POINTS = 2  # a box with fewer ray hits is not a training target (nothing to see)


@dataclass(frozen=True)
class Sample:
    """A ray-cast frame: ``points`` (P, 3), ``boxes`` (M, 7) visible ground truth in the grid,
    ``labels`` (M,); ``visible`` (K,) bool and ``hits`` (K,) ray hits over the frame's K boxes."""

    points: torch.Tensor
    boxes: torch.Tensor
    labels: torch.Tensor
    visible: np.ndarray
    hits: np.ndarray


def make_sample(frame: Frame, rng: np.random.Generator) -> Sample:
    """Ray-cast ``frame`` and keep the boxes with :data:`MIN_POINTS` hits inside the grid."""
    points, hits = raycast(frame.boxes, rng=rng)
    keep = (hits >= MIN_POINTS) & (np.abs(frame.boxes[:, :2]) < RANGE).all(1)
    return Sample(
        torch.from_numpy(points),
        torch.from_numpy(frame.boxes[keep]).float(),
        torch.from_numpy(frame.labels[keep]),
        keep,
        hits,
    )


def train_step(model, optimizer, batch: list[Sample], rng: np.random.Generator) -> dict:
    """One optimisation step on ``batch`` (each sample randomly flipped); returns the losses."""
    grids, boxes, labels = [], [], []
    for s in batch:
        axis = rng.choice(["none", "x", "y", "xy"])
        if axis != "none":
            s = flip(LidarSample(s.points, s.boxes, s.labels), str(axis))
        grids.append(rasterize(s.points))
        boxes.append(s.boxes)
        labels.append(s.labels)
    model.train()
    heat, reg = model(torch.stack(grids))
    losses = detection_loss(heat, reg, boxes, labels)
    optimizer.zero_grad()
    losses["total"].backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
    optimizer.step()
    return {k: float(v.detach()) for k, v in losses.items()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/bev_detector"))
    parser.add_argument("--scenes", type=int, default=3)
    parser.add_argument("--samples", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--epochs", type=int, default=17)
    parser.add_argument("--minutes", type=float, default=4.0, help="training time cap")
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--lr", type=float, default=2e-3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)

    world = simulate_world(
        args.out / "world_train", scenes=args.scenes, samples=args.samples, seed=args.seed
    )
    start = time.perf_counter()
    samples = [make_sample(f, rng) for f in load_frames(world.dataroot, VERSION)]
    print(f"ray-cast {len(samples)} frames in {time.perf_counter() - start:.1f} s")

    model = BEVNet(len(CLASS_NAMES))
    optimizer = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    history = []
    start = time.perf_counter()
    for epoch in range(1, args.epochs + 1):
        order = rng.permutation(len(samples))
        steps = [
            train_step(model, optimizer, [samples[i] for i in order[k : k + args.batch]], rng)
            for k in range(0, len(order), args.batch)
        ]
        mean = {key: float(np.mean([s[key] for s in steps])) for key in steps[0]}
        elapsed = time.perf_counter() - start
        history.append({"epoch": epoch, "seconds": elapsed, **mean})
        print(
            f"epoch {epoch:2d}  loss {mean['total']:.3f}  qfl {mean['qfl']:.3f}  "
            f"ciou {mean['ciou']:.3f}  heading {mean['heading']:.3f}  ({elapsed:.0f} s)"
        )
        if elapsed > 60.0 * args.minutes:
            break
    args.out.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": model.state_dict(), "classes": CLASS_NAMES}, args.out / "model.pt")
    (args.out / "train_log.json").write_text(json.dumps(history, indent=2))
    print(f"wrote {args.out / 'model.pt'}")


if __name__ == "__main__":
    main()
