"""Speed of the nuScenes detection reader and submission writer/reader on a val-sized file.

Builds an in-memory split (``--scenes`` x ``--samples`` samples with random 32-hex tokens) and a
detection file with about ``--boxes`` raw boxes per sample (the ten detection classes, rounded
values and ``attribute_name`` as detectors publish them), then times, median of ``--runs``:

* ``read_detections`` of the detection file;
* ``write_submission`` of tracks made from those detections (every tracking-class box, one id
  per box);
* ``read_submission`` of the file just written.

It prints wall and CPU seconds (CPU time is the steadier figure on a shared machine). With
numba the readers and the writer take their fast path (``datasets.nuscenes._scan``);
``--reference`` also times the reference path (orjson objects, numba off) on the same files.

Usage::

    python benchmarks/io_speed.py [--scenes 150] [--samples 40] [--boxes 300] [--runs 3]
        [--reference]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import orjson

from easypoly import _numba
from easypoly.boxes import quaternion_from_yaw
from easypoly.datasets.nuscenes import (
    DETECTION_CLASSES,
    read_detections,
    read_submission,
    write_submission,
)
from easypoly.datasets.nuscenes.submission import warm_up_io
from easypoly.datasets.nuscenes.tables import SceneInfo, Split
from easypoly.tracks import TrackBoxes

_ATTRIBUTES = ("vehicle.moving", "vehicle.parked", "pedestrian.moving", "cycle.with_rider", "")


def make_split(scenes: int, samples: int, seed: int = 0) -> Split:
    """An in-memory split of ``scenes`` scenes of ``samples`` key frames (2 Hz), random tokens."""
    rng = np.random.default_rng(seed)
    out = []
    for s in range(scenes):
        tokens = [rng.bytes(16).hex() for _ in range(samples)]
        out.append(
            SceneInfo(
                name=f"scene-{s:04d}",
                token=rng.bytes(16).hex(),
                sample_tokens=tokens,
                timestamps=1.5e9 + s * 1000.0 + 0.5 * np.arange(samples),
                ego_translation=np.zeros((samples, 3)),
                ego_rotation=np.tile([1.0, 0.0, 0.0, 0.0], (samples, 1)),
            )
        )
    return Split(dataroot=Path("."), version="v1.0-bench", name="bench_val", scenes=out)


def write_detection_file(path: Path, split: Split, boxes: int, seed: int = 0) -> int:
    """Write about ``boxes`` detections per sample of ``split`` to ``path``; return the total."""
    rng = np.random.default_rng(seed)
    counts = rng.poisson(boxes, len(split.sample_tokens))
    n = int(counts.sum())
    center = (rng.uniform(-60, 60, (n, 3)) + [600.0, 1600.0, 0.0]).round(3).tolist()
    size = rng.uniform(0.4, 12.0, (n, 3)).round(3).tolist()
    rotation = quaternion_from_yaw(rng.uniform(-np.pi, np.pi, n)).round(8).tolist()
    velocity = rng.normal(0.0, 3.0, (n, 2)).round(3).tolist()
    score = rng.uniform(0.0, 1.0, n).round(6).tolist()
    names = [DETECTION_CLASSES[i] for i in rng.integers(0, len(DETECTION_CLASSES), n).tolist()]
    attrs = [_ATTRIBUTES[i] for i in rng.integers(0, len(_ATTRIBUTES), n).tolist()]
    results: dict[str, list[dict]] = {}
    start = 0
    for token, count in zip(split.sample_tokens, counts.tolist(), strict=True):
        results[token] = [
            {
                "sample_token": token,
                "translation": center[i],
                "size": size[i],
                "rotation": rotation[i],
                "velocity": velocity[i],
                "detection_name": names[i],
                "detection_score": score[i],
                "attribute_name": attrs[i],
            }
            for i in range(start, start + count)
        ]
        start += count
    meta = {"use_lidar": True, "use_camera": False, "use_radar": False, "use_map": False}
    path.write_bytes(orjson.dumps({"meta": meta, "results": results}))
    return n


def _median_seconds(fn, runs: int) -> tuple[tuple[float, float], object]:
    """Median (wall, CPU) seconds of ``runs`` calls of ``fn``, and its last result."""
    wall, cpu, result = [], [], None
    for _ in range(runs):
        result = None  # free the previous result before the next run
        start, start_cpu = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return (statistics.median(wall), statistics.median(cpu)), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=150)
    parser.add_argument("--samples", type=int, default=40)
    parser.add_argument("--boxes", type=int, default=300, help="mean raw boxes per sample")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument(
        "--reference", action="store_true", help="also time the reference path (numba off)"
    )
    args = parser.parse_args()
    paths = [("fast path" if _numba.enabled() else "numba off", True)]
    if args.reference and _numba.enabled():
        paths.append(("reference", False))
    for label, fast in paths:
        _numba._state["enabled"] = fast
        if fast:
            warm_up_io()
        print(f"--- {label}")
        run(args)


def run(args: argparse.Namespace) -> None:
    """Time the three calls on files made for ``args``."""

    split = make_split(args.scenes, args.samples)
    with tempfile.TemporaryDirectory() as tmp:
        det_path = Path(tmp) / "detections.json"
        out_path = Path(tmp) / "tracks.json"
        n = write_detection_file(det_path, split, args.boxes)
        mib = det_path.stat().st_size / 2**20
        print(f"{len(split.sample_tokens)} samples, {n} detections, {mib:.0f} MiB")

        t_read, dets = _median_seconds(lambda: read_detections(det_path, split), args.runs)
        tracks = {
            token: TrackBoxes(boxes, np.arange(len(boxes), dtype=np.int64))
            for token, boxes in dets.by_sample.items()
        }
        kept = sum(len(t) for t in tracks.values())
        del dets
        t_write, _ = _median_seconds(lambda: write_submission(out_path, split, tracks), args.runs)
        out_mib = out_path.stat().st_size / 2**20
        t_sub, _ = _median_seconds(lambda: read_submission(out_path, split), args.runs)
    rows = [
        ("read_detections", t_read, f"{n} boxes, {mib:.0f} MiB"),
        ("write_submission", t_write, f"{kept} boxes, {out_mib:.0f} MiB"),
        ("read_submission", t_sub, f"{kept} boxes"),
    ]
    print(f"{'':18s}{'wall':>8s}{'CPU':>8s}")
    for name, (wall, cpu), what in rows:
        print(f"{name:18s}{wall:7.2f}s{cpu:7.2f}s  ({what})")
    print(f"median of {args.runs} runs (CPU: this process; the machine may be shared)")


if __name__ == "__main__":
    main()
