"""Greedy vs hierarchical NMS on the demonstration detector's raw output: mAP and AMOTA.

    python examples/bev_detector/evaluate.py --out runs/bev_detector

Decodes every cell's box (``raw``: no NMS, many overlapping candidates per object) and filters
them with (a) greedy rotated-IoU NMS or (b) CNMSMM's hierarchical NMS (Circle, then Gaussian
Soft-NMS; :mod:`easypoly.detect`). Scored by

- detection AP per class of :data:`raycast.CLASS_NAMES`: nuScenes-style AP at a 2 m BEV centre
  distance (the devkit's interpolation over recall 0.1-1, minimum precision 0.1);
- tracking AMOTA per class: the detections written as a nuScenes submission (world frame),
  tracked by ``easypoly track`` (preset ``easypoly``, its own NMS off: the detections are
  already filtered) and scored by the library's fast evaluator.

Field of view: the ground truth of both metrics is the boxes the detector can see, those with
:data:`train.MIN_POINTS` ray hits and the centre inside the grid (:func:`train.make_sample`),
within the evaluator's class range. For AMOTA the world's ``num_lidar_pts`` are rewritten to the
ray hits (0 for the boxes out of view), so the evaluator's own zero-points filter drops the rest.

Protocol: each NMS kind gets the same budget on a validation world (``--val-seed``): 9 NMS
settings (:data:`GRIDS`), each tracked at every tracker score threshold of :data:`SCORE_GRID`;
per class the best threshold, per kind the setting of the best mean AMOTA. The chosen settings
then run once on each test world (``--test-seeds``), with a paired scene bootstrap of the
hierarchical - greedy differences. Writes ``<out>/eval/validation.json`` and ``results.json``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from model import BEVNet, decode, rasterize
from raycast import CLASS_NAMES, Frame, load_frames, to_world, yaw_quaternion
from train import SPLIT, VERSION, Sample, make_sample

from easypoly.cli import main as cli
from easypoly.detect import greedy_nms, hierarchical_nms
from easypoly.eval.bootstrap import draw_amota, scene_draws
from easypoly.eval.nuscenes.fast_data import CLASS_RANGE, prepare
from easypoly.eval.nuscenes_fast import metrics_from_prepared
from easypoly.sim import simulate_world

CANDIDATES = 500  # raw boxes per frame, best first
MAX_BOXES = 300  # kept per frame (the nuScenes evaluator allows 500)
CANDIDATE_SCORE = 0.01  # raw floor; the tracker's threshold (SCORE_GRID) filters further
CIRCLE_RADIUS = (2.0, 0.418)  # m, CenterPoint's car / pedestrian radii (sqrt of min_radius)
#: Validation grids, 9 NMS settings per kind.
GRIDS: dict[str, list[dict[str, float]]] = {
    "greedy": [{"iou": t} for t in (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)],
    "hierarchical": [
        {"radius_scale": r, "sigma": s} for r in (1.0, 2.0, 4.0) for s in (0.25, 0.5, 1.0)
    ],
}
SCORE_GRID = (0.1, 0.2, 0.3, 0.4, 0.5)  # preprocess.score_threshold, tried per class
ATTRIBUTE = {"car": "vehicle.moving", "pedestrian": "pedestrian.moving"}


@dataclass(frozen=True)
class World:
    """A simulated world ray-cast, with its detector candidates (one tuple per frame)."""

    dataroot: Path
    frames: list[Frame]
    samples: list[Sample]
    candidates: list[tuple[torch.Tensor, ...]]


def in_range(boxes: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """(M,) bool: ego-frame box centres within the evaluator's range of their class."""
    limit = torch.tensor([float(CLASS_RANGE[c]) for c in CLASS_NAMES], dtype=boxes.dtype)
    return torch.hypot(boxes[:, 0], boxes[:, 1]) < limit[labels]


def raw_detections(model: BEVNet, points: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Every cell's box for each class: ``boxes`` (N, 7) ego frame, ``scores`` (N,),
    ``labels`` (N,), the best :data:`CANDIDATES` with score >= :data:`CANDIDATE_SCORE`."""
    with torch.no_grad():
        heat, reg = model(rasterize(points)[None])
    boxes = decode(reg)[0]
    scores = torch.sigmoid(heat[0]).reshape(heat.shape[1], -1)  # (C, H * W)
    labels = torch.arange(heat.shape[1])[:, None].expand_as(scores)
    flat = scores.reshape(-1)
    order = torch.argsort(flat, descending=True)[:CANDIDATES]
    order = order[flat[order] >= CANDIDATE_SCORE]
    return boxes[order % boxes.shape[0]].double(), flat[order].double(), labels.reshape(-1)[order]


def apply_nms(kind: str, params: dict, boxes, scores, labels) -> tuple[torch.Tensor, ...]:
    """(N, 7), (N,), (N,) candidates -> the kept ones under ``kind`` and its ``params`` (a
    :data:`GRIDS` entry), best first, within the class range."""
    if kind == "raw":
        keep, final = torch.ones_like(scores, dtype=torch.bool), scores
    elif kind == "greedy":
        keep, final = greedy_nms(boxes, scores, labels, params["iou"]), scores
    else:
        radius = tuple(params["radius_scale"] * r for r in CIRCLE_RADIUS)
        result = hierarchical_nms(boxes, scores, labels, radius, params["sigma"], CANDIDATE_SCORE)
        keep, final = result.keep, result.scores
    index = torch.nonzero(keep & in_range(boxes, labels)).squeeze(1)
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


def class_ap(world: World, preds: list, frames: list[int] | None = None) -> dict[str, float]:
    """AP per class over ``frames`` (indices, repeats allowed; default all) of ``world``."""
    frames = range(len(preds)) if frames is None else frames
    truth = []
    for f in frames:
        s = world.samples[f]
        inside = in_range(s.boxes, s.labels)
        truth.append((s.boxes[inside], s.labels[inside]))
    chosen = [preds[f] for f in frames]
    return {c: average_precision(chosen, truth, i) for i, c in enumerate(CLASS_NAMES)}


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


def restrict_to_view(dataroot: Path, frames: list[Frame], samples: list[Sample]) -> None:
    """Rewrite the detected classes' ``num_lidar_pts`` to the ray hits of the boxes in view and
    0 for the others (``num_radar_pts`` 0), so the evaluator drops what the detector can't see."""
    hits = {
        token: int(h) if seen else 0
        for frame, s in zip(frames, samples, strict=True)
        for token, h, seen in zip(frame.tokens, s.hits, s.visible, strict=True)
    }
    path = dataroot / VERSION / "sample_annotation.json"
    rows = json.loads(path.read_text())
    for row in rows:
        if row["token"] in hits:
            row["num_lidar_pts"], row["num_radar_pts"] = hits[row["token"]], 0
    path.write_text(json.dumps(rows))


def load_world(model: BEVNet, path: Path, scenes: int, samples: int, seed: int) -> World:
    """Simulate, ray-cast and restrict to view a world; decode its candidates."""
    world = simulate_world(path, scenes=scenes, samples=samples, seed=seed)
    frames = load_frames(world.dataroot, VERSION)
    rng = np.random.default_rng(seed)
    cast = [make_sample(f, rng) for f in frames]
    restrict_to_view(Path(world.dataroot), frames, cast)
    raw = [raw_detections(model, s.points) for s in cast]
    return World(Path(world.dataroot), frames, cast, raw)


def track(world: World, detections: Path, tracks: Path, thresholds: dict[str, float]):
    """Track ``detections`` (preset ``easypoly``, NMS off, per-class ``thresholds``); the
    evaluator's prepared split of the tracks."""
    argv = ["track", "--dataroot", str(world.dataroot), "--version", VERSION, "--split", SPLIT]
    argv += ["--detections", str(detections), "--out", str(tracks), "--workers", "1", "--quiet"]
    argv += ["--set", "preprocess.nms.enabled=false"]
    for c, t in thresholds.items():
        argv += ["--set", f"preprocess.score_threshold.{c}={t}"]
    if cli(argv) != 0:
        raise RuntimeError(f"easypoly track failed on {detections}")
    return prepare(world.dataroot, VERSION, SPLIT, tracks)


def class_amota(prepared) -> dict[str, float]:
    summary, _ = metrics_from_prepared(prepared)
    return {c: float(summary["label_metrics"]["amota"][c]) for c in CLASS_NAMES}


def tune(world: World, kind: str, out: Path) -> dict:
    """The :data:`GRIDS` setting of ``kind`` and the per-class :data:`SCORE_GRID` thresholds
    of the best validation mean AMOTA; every trial in ``trials``."""
    trials = []
    detections, tracks = out / "detections.json", out / "tracks.json"
    for params in GRIDS[kind]:
        preds = [apply_nms(kind, params, *r) for r in world.candidates]
        write_submission(detections, world.frames, preds)
        amota = {}
        for t in SCORE_GRID:
            amota[t] = class_amota(track(world, detections, tracks, dict.fromkeys(CLASS_NAMES, t)))
        best = {c: max(SCORE_GRID, key=lambda t, c=c: amota[t][c]) for c in CLASS_NAMES}
        trials.append(
            {
                "params": params,
                "thresholds": best,
                "ap": class_ap(world, preds),
                "amota": {c: amota[best[c]][c] for c in CLASS_NAMES},
                "amota_by_threshold": {str(t): a for t, a in amota.items()},
            }
        )
    choice = max(trials, key=lambda r: np.mean(list(r["amota"].values())))
    return {**choice, "trials": trials}


def interval(values: np.ndarray) -> list[float]:
    return [float(v) for v in np.nanpercentile(values, [2.5, 97.5])]


def test(world: World, choices: dict, out: Path, draws: int) -> dict:
    """Held-out figures of the chosen settings, with a paired scene bootstrap (``draws``) of
    the hierarchical - greedy AP and AMOTA differences (95% percentile intervals)."""
    preds = {"raw": [apply_nms("raw", {}, *r) for r in world.candidates]}
    result = {"raw": {"ap": class_ap(world, preds["raw"])}}
    prepared = {}
    for kind, choice in choices.items():
        preds[kind] = [apply_nms(kind, choice["params"], *r) for r in world.candidates]
        detections, tracks = out / f"{kind}_detections.json", out / f"{kind}_tracks.json"
        write_submission(detections, world.frames, preds[kind])
        prepared[kind] = track(world, detections, tracks, choice["thresholds"])
        result[kind] = {"ap": class_ap(world, preds[kind]), "amota": class_amota(prepared[kind])}
    for kind in preds:
        result[kind]["boxes_per_frame"] = float(np.mean([len(p[1]) for p in preds[kind]]))
    draw = scene_draws(prepared["greedy"], draws, seed=0)
    scenes = sorted({f.scene_token for f in world.frames})
    frames_of = [[i for i, f in enumerate(world.frames) if f.scene_token == s] for s in scenes]
    spread = {"ap": {}, "amota": {kind: draw_amota(prepared[kind], draw)[1] for kind in choices}}
    for kind in choices:
        rows = [class_ap(world, preds[kind], [f for s in d for f in frames_of[s]]) for d in draw]
        spread["ap"][kind] = {c: np.array([r[c] for r in rows]) for c in CLASS_NAMES}
    result["difference"] = {
        c: {
            m: [
                result["hierarchical"][m][c] - result["greedy"][m][c],
                interval(spread[m]["hierarchical"][c] - spread[m]["greedy"][c]),
            ]
            for m in spread
        }
        for c in CLASS_NAMES
    }
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/bev_detector"))
    parser.add_argument("--scenes", type=int, default=6, help="per world")
    parser.add_argument("--samples", type=int, default=20)
    parser.add_argument("--val-seed", type=int, default=2, help="not the training seed")
    parser.add_argument("--test-seeds", type=int, nargs="+", default=[1, 3, 4])
    parser.add_argument("--draws", type=int, default=200, help="bootstrap draws per test world")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    checkpoint = torch.load(args.out / "model.pt", weights_only=True)
    model = BEVNet(len(checkpoint["classes"]))
    model.load_state_dict(checkpoint["state_dict"])
    model.eval()
    out = args.out / "eval"
    out.mkdir(parents=True, exist_ok=True)

    val = load_world(model, args.out / "world_val", args.scenes, args.samples, args.val_seed)
    choices = {kind: tune(val, kind, out) for kind in GRIDS}
    (out / "validation.json").write_text(json.dumps(choices, indent=2))
    for kind, c in choices.items():
        print(f"validation {kind}: {c['params']} {c['thresholds']} AP {c['ap']} AMOTA {c['amota']}")

    results = {}
    for seed in args.test_seeds:
        world = load_world(model, args.out / f"world_test{seed}", args.scenes, args.samples, seed)
        results[seed] = test(world, choices, out, args.draws)
        for kind in ("raw", *GRIDS):
            row = results[seed][kind]
            boxes, amota = row["boxes_per_frame"], row.get("amota", "-")
            print(f"test {seed} {kind}: {boxes:.1f} boxes/frame AP {row['ap']} AMOTA {amota}")
        print(f"test {seed} hierarchical - greedy [95% interval]: {results[seed]['difference']}")
    (out / "results.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
