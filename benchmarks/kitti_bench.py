"""KITTI val benchmark: tracking speed (frames per second) and the KITTI 3D MOT / HOTA figures.

Tracks every sequence of the split with one preset (all three classes in one tracker), times
the tracking alone (detections already in memory, no file I/O; the first sequence is run once
before timing so that numba compilation is not counted), then evaluates the result files at
3D IoU 0.25 and 0.5, written with each score column (``frame``: the online per-frame scores;
``track``: each track's mean, see :func:`easypoly.datasets.kitti.run.track_level_scores`)::

    /work/venv/bin/python benchmarks/kitti_bench.py --data ../shared/data/kitti \
        --out benchmarks/results/kitti_val.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from easypoly.config import load_config
from easypoly.datasets.kitti import CLASS_TO_KITTI_TYPE, read_labels, read_results
from easypoly.datasets.kitti.run import (
    BOX2D_MODES,
    SCORE_MODES,
    SCORE_OUTPUTS,
    confident_tracks,
    load_split_inputs,
    track_split,
)
from easypoly.eval.kitti.hota import evaluate_sequences
from easypoly.eval.kitti.mot import evaluate_class

CLASSES = ("car", "pedestrian", "cyclist")
HOTA_CLASSES = ("car", "pedestrian")  # the classes TrackEval's Kitti2DBox evaluates


def load_split(data: Path, seqmap_path: str, score: str = "auto") -> tuple[list, list, dict]:
    """(inputs of :func:`load_split_inputs`, [(sequence, frames)], {sequence: labels})."""
    inputs = load_split_inputs(
        data / "detections/pointrcnn", data / seqmap_path, data / "calib", score
    )
    seqmap = [(s, n) for s, n, _, _ in inputs]
    labels = {s: read_labels(data / "label_02" / f"{s}.txt") for s, _ in seqmap}
    return inputs, seqmap, labels


def train_thresholds(
    config, data: Path, score: str = "auto", box2d: str = "detection", score_out: str = "detector"
) -> dict[str, float]:
    """Per KITTI type, the best-MOTA track-score threshold (3D IoU 0.25) on the train split."""
    inputs, seqmap, labels = load_split(data, "splits/train.seqmap", score)
    results, _ = track_split(config, inputs, None, scores="track", box2d=box2d, score_out=score_out)
    return {
        CLASS_TO_KITTI_TYPE[c]: evaluate_class(labels, results, seqmap, c, 0.25)["score_threshold"]
        for c in HOTA_CLASSES
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="../shared/data/kitti", help="KITTI data folder")
    parser.add_argument("--seqmap", default="splits/val.seqmap", help="relative to --data")
    parser.add_argument("--config", default="kitti", help="preset name or YAML")
    parser.add_argument(
        "--score-scale",
        default="auto",
        choices=("auto", "logit", "probability", "raw"),
        help="detection scores (as easypoly kitti track; raw for the ab3dmot preset)",
    )
    parser.add_argument(
        "--box2d",
        default="detection",
        choices=BOX2D_MODES,
        help="result 2D boxes (as easypoly kitti track; detection for the ab3dmot preset)",
    )
    parser.add_argument(
        "--score-out",
        default="detector",
        choices=SCORE_OUTPUTS,
        help="scale of the written scores (as easypoly kitti track)",
    )
    parser.add_argument("--repeat", type=int, default=3, help="timed runs (the best is kept)")
    parser.add_argument("--out", default=None, help="write the figures as JSON here")
    args = parser.parse_args()

    data = Path(args.data)
    config = load_config(args.config, default_base="kitti")
    inputs, seqmap, labels = load_split(data, args.seqmap, args.score_scale)
    track_split(config, inputs[:1], None)  # warm-up (numba compilation)
    runs = []
    for _ in range(args.repeat):
        results, run = track_split(config, inputs, None)
        runs.append(run)
    best = min(runs, key=lambda r: r.seconds)
    mot, eval_s = {}, 0.0
    for scores in SCORE_MODES:
        # evaluate what a user gets: the result files as written
        with tempfile.TemporaryDirectory() as tmp:
            track_split(
                config, inputs, tmp, scores=scores, box2d=args.box2d, score_out=args.score_out
            )
            results = {s: read_results(Path(tmp) / f"{s}.txt") for s, _ in seqmap}
        start = time.perf_counter()
        mot[scores] = {
            str(iou): {c: evaluate_class(labels, results, seqmap, c, iou) for c in CLASSES}
            for iou in (0.25, 0.5)
        }
        eval_s = time.perf_counter() - start
    # HOTA takes every box as given (no score ranking): as written, and on the tracks above
    # the best-MOTA score threshold of the train split (track scores; never picked on val)
    min_score = train_thresholds(config, data, args.score_scale, args.box2d, args.score_out)
    confident = {s: confident_tracks(r, min_score) for s, r in results.items()}
    hota = {
        "all tracks": {c: evaluate_sequences(labels, results, seqmap, c) for c in HOTA_CLASSES},
        "train threshold": {
            c: evaluate_sequences(labels, confident, seqmap, c) for c in HOTA_CLASSES
        },
    }
    summary = {
        "seqmap": args.seqmap,
        "config": args.config,
        "score_scale": args.score_scale,
        "box2d": args.box2d,
        "score_out": args.score_out,
        "frames": best.frames,
        "tracking_seconds": best.seconds,
        "fps": best.fps,
        "fps_runs": [r.fps for r in runs],
        "eval_seconds_two_thresholds": eval_s,  # one score column
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus",
        "kitti_3d_mot_by_scores": mot,
        "hota": hota,
        "hota_train_thresholds": min_score,
    }
    print(f"{best.frames} frames in {best.seconds:.2f} s: {best.fps:.0f} frames/s")
    for (scores, iou), per_class in (((m, i), r) for m in mot for i, r in mot[m].items()):
        for c, r in per_class.items():
            print(
                f"scores {scores:<5} IoU {iou} {c:<10} sAMOTA {100 * r['sAMOTA']:6.2f}"
                f" AMOTA {100 * r['AMOTA']:6.2f}"
                f" MOTA {100 * r['MOTA']:6.2f} MOTP {100 * r['MOTP']:6.2f} IDS {r['IDS']:4d}"
                f" FRAG {r['FRAG']:4d} FP {r['FP']:5d} FN {r['FN']:5d}"
            )
    print("train thresholds (track scores):", min_score)
    for (which, c), r in (((w, c), r) for w in hota for c, r in hota[w].items()):
        print(
            f"{which:<15} HOTA {c:<10} HOTA {100 * r['HOTA']:.3f} DetA {100 * r['DetA']:.3f} "
            f"AssA {100 * r['AssA']:.3f} MOTA {100 * r['MOTA']:.3f} IDF1 {100 * r['IDF1']:.3f}"
        )
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
