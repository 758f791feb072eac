"""Greedy vs hierarchical NMS on the demonstration detector's raw output: mAP and AMOTA.

    python examples/bev_detector/evaluate.py --out runs/bev_detector

Simulates held-out scenes (``<out>/world_test``, another seed than training), ray-casts them,
decodes every cell's box (``raw``: no NMS, many overlapping candidates per object) and filters
them with (a) greedy rotated-IoU NMS and (b) CNMSMM's hierarchical NMS (Circle, then Gaussian
Soft-NMS; :mod:`easypoly.detect`). For each:

- detection mAP over :data:`raycast.CLASS_NAMES`: nuScenes-style AP at a 2 m BEV centre
  distance (the devkit's interpolation over recall 0.1-1, minimum precision 0.1), against the
  ground truth with ray hits inside the grid (:func:`train.make_sample`);
- tracking AMOTA: the detections written as a nuScenes submission (world frame), tracked by
  ``easypoly track`` (preset ``easypoly`` with its own NMS off: the detections are already
  filtered) and scored by the fast evaluator, per class and over the detected classes.

Writes ``<out>/eval/{raw,greedy,hierarchical}*.json`` and ``<out>/eval/results.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch
from model import BEVNet, decode, rasterize
from raycast import CLASS_NAMES, load_frames, to_world, yaw_quaternion
from train import SPLIT, VERSION, make_sample

from easypoly.detect import greedy_nms, hierarchical_nms
from easypoly.eval.nuscenes_fast import evaluate_fast
from easypoly.sim import simulate_world

CANDIDATES = 1000  # raw boxes per frame, best first
MAX_BOXES = 300  # kept per frame (the nuScenes evaluator allows 500)
SCORE_THRESHOLD = 0.05
GREEDY_IOU = 0.2  # CenterPoint's rotated-NMS threshold
CIRCLE_RADIUS = (2.0, 0.418)  # m, CenterPoint's car / pedestrian radii (sqrt of min_radius)
SOFT_SIGMA = 0.5
ATTRIBUTE = {"car": "vehicle.moving", "pedestrian": "pedestrian.moving"}


def raw_detections(model: BEVNet, points: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Every cell's box for each class: ``boxes`` (N, 7) ego frame, ``scores`` (N,),
    ``labels`` (N,), the best :data:`CANDIDATES` with score >= :data:`SCORE_THRESHOLD`."""
    with torch.no_grad():
        heat, reg = model(rasterize(points)[None])
    boxes = decode(reg)[0]
    scores = torch.sigmoid(heat[0]).reshape(heat.shape[1], -1)  # (C, H * W)
    labels = torch.arange(heat.shape[1])[:, None].expand_as(scores)
    flat = scores.reshape(-1)
    order = torch.argsort(flat, descending=True)[:CANDIDATES]
    order = order[flat[order] >= SCORE_THRESHOLD]
    return boxes[order % boxes.shape[0]].double(), flat[order].double(), labels.reshape(-1)[order]


def apply_nms(kind: str, boxes, scores, labels) -> tuple[torch.Tensor, ...]:
    """(N, 7), (N,), (N,) candidates -> the kept ones under ``kind``, best first."""
    if kind == "raw":
        keep, final = torch.ones_like(scores, dtype=torch.bool), scores
    elif kind == "greedy":
        keep, final = greedy_nms(boxes, scores, labels, GREEDY_IOU), scores
    else:
        result = hierarchical_nms(boxes, scores, labels, CIRCLE_RADIUS, SOFT_SIGMA, SCORE_THRESHOLD)
        keep, final = result.keep, result.scores
    index = torch.nonzero(keep).squeeze(1)
    index = index[torch.argsort(final[index], descending=True)][:MAX_BOXES]
    return boxes[index], final[index], labels[index]


def average_precision(preds: list, truth: list, label: int, distance: float = 2.0) -> float:
    """nuScenes-style AP of class ``label``: ``preds[f]`` = (boxes, scores, labels) and
    ``truth[f]`` = (boxes, labels) of frame f, matched greedily by score at BEV centre
    ``distance`` (m)."""
    rows = [
        (float(s), f, b[:2].numpy())
        for f, (boxes, scores, labels) in enumerate(preds)
        for b, s, lab in zip(boxes, scores, labels, strict=True)
        if lab == label
    ]
    gt = [t_boxes[t_labels == label, :2].numpy() for t_boxes, t_labels in truth]
    n_gt = sum(len(g) for g in gt)
    if n_gt == 0 or not rows:
        return 0.0
    rows.sort(key=lambda r: -r[0])
    taken = [np.zeros(len(g), dtype=bool) for g in gt]
    tp = np.zeros(len(rows))
    for k, (_, f, xy) in enumerate(rows):
        if len(gt[f]) == 0:
            continue
        d = np.where(taken[f], np.inf, np.hypot(*(gt[f] - xy).T))
        j = int(np.argmin(d))
        if d[j] < distance:
            taken[f][j] = True
            tp[k] = 1.0
    cum = np.cumsum(tp)
    recall, precision = cum / n_gt, cum / np.arange(1, len(rows) + 1)
    precision = np.interp(np.linspace(0, 1, 101), recall, precision, right=0)[11:]
    return float(np.mean(np.clip(precision - 0.1, 0.0, None)) / 0.9)


def write_submission(path: Path, frames, preds) -> None:
    """World-frame nuScenes detection submission of ``preds`` (one per frame)."""
    results = {}
    for frame, (boxes, scores, labels) in zip(frames, preds, strict=True):
        world = to_world(boxes.numpy(), frame.ego_xy, frame.ego_yaw)
        results[frame.sample_token] = [
            {
                "sample_token": frame.sample_token,
                "translation": [float(v) for v in b[:3]],
                "size": [float(v) for v in b[3:6]],
                "rotation": yaw_quaternion(float(b[6])),
                "velocity": [0.0, 0.0],
                "detection_name": CLASS_NAMES[int(lab)],
                "detection_score": float(s),
                "attribute_name": ATTRIBUTE[CLASS_NAMES[int(lab)]],
            }
            for b, s, lab in zip(world, scores, labels, strict=True)
        ]
    meta = {"use_camera": False, "use_lidar": True, "use_radar": False, "use_map": False,
            "use_external": False}  # fmt: skip
    path.write_text(json.dumps({"meta": meta, "results": results}))


def track_amota(world, detections: Path, tracks: Path) -> dict[str, float]:
    """Track ``detections`` with the ``easypoly`` preset (NMS off); AMOTA per detected class
    and their mean."""
    subprocess.run(
        [sys.executable, "-c", "import sys; from easypoly.cli import main; sys.exit(main())",
         "track", "--dataroot", str(world.dataroot), "--version", VERSION,
         "--split", SPLIT, "--detections", str(detections), "--out", str(tracks),
         "--config", "easypoly", "--set", "preprocess.nms.enabled=false", "--quiet"],
        check=True,
    )  # fmt: skip
    summary = evaluate_fast(world.dataroot, VERSION, SPLIT, tracks)
    amota = {c: float(summary["label_metrics"]["amota"][c]) for c in CLASS_NAMES}
    return {**amota, "mean": float(np.mean(list(amota.values())))}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/bev_detector"))
    parser.add_argument("--scenes", type=int, default=3)
    parser.add_argument("--samples", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1, help="not the training seed")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    checkpoint = torch.load(args.out / "model.pt", weights_only=True)
    model = BEVNet(len(checkpoint["classes"]))
    model.load_state_dict(checkpoint["state_dict"])
    model.eval()

    world = simulate_world(
        args.out / "world_test", scenes=args.scenes, samples=args.samples, seed=args.seed
    )
    frames = load_frames(world.dataroot, VERSION)
    rng = np.random.default_rng(args.seed)
    samples = [make_sample(f, rng) for f in frames]
    truth = [(s.boxes, s.labels) for s in samples]
    raw = [raw_detections(model, s.points) for s in samples]
    out = args.out / "eval"
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for kind in ("raw", "greedy", "hierarchical"):
        preds = [apply_nms(kind, *r) for r in raw]
        ap = {c: average_precision(preds, truth, i) for i, c in enumerate(CLASS_NAMES)}
        row = {
            "boxes_per_frame": float(np.mean([len(p[1]) for p in preds])),
            "ap": {**ap, "mean": float(np.mean(list(ap.values())))},
        }
        if kind != "raw":  # raw output is not a tracker input (up to CANDIDATES boxes a frame)
            detections = out / f"{kind}_detections.json"
            write_submission(detections, frames, preds)
            row["amota"] = track_amota(world, detections, out / f"{kind}_tracks.json")
        results[kind] = row
        amota = row.get("amota", {}).get("mean", float("nan"))
        print(
            f"{kind:13s} boxes/frame {row['boxes_per_frame']:6.1f}  mAP {row['ap']['mean']:.3f} "
            f"(car {ap['car']:.3f}, pedestrian {ap['pedestrian']:.3f})  AMOTA {amota:.3f}"
        )
    (out / "results.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
