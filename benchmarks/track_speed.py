"""Tracking speed on a nuScenes-val-sized simulated world (150 scenes x 40 samples).

    /work/venv/bin/python benchmarks/track_speed.py [--scenes 150] [--repeat 5] [--workers 2]

Reports, for the ``easypoly`` and ``fastpoly`` presets: frames per second of the tracker
alone (``Tracker.step`` over every frame, reading and writing excluded; median of
``--repeat`` runs) in wall and in CPU time, the median CPU time per stage and per frame,
the end-to-end time of ``easypoly track`` (read + track + write, serial and with
``--workers``), the peak memory of the tracker, and -- separately -- import time and the
numba warm-up (first frames, JIT compilation or cache load). Raw detector density: the
simulated world's boxes plus ``--clutter`` low-score boxes per sample (scores 0.01-0.10, below
the score-filter threshold of their class, as a raw detector head emits them), so that the
score filter sees a few hundred boxes per sample. Truck's threshold is 0 in both presets, so
clutter is drawn from the other six classes.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

T_IMPORT = time.perf_counter()
import easypoly.tracker  # noqa: E402, F401  (import time is reported)

IMPORT_S = time.perf_counter() - T_IMPORT

from easypoly import _numba  # noqa: E402
from easypoly.boxes import Boxes  # noqa: E402
from easypoly.classes import CLASS_ID, NUSCENES_TRACKING_CLASSES  # noqa: E402
from easypoly.commands.track import scene_inputs  # noqa: E402
from easypoly.config import load_config  # noqa: E402
from easypoly.datasets.nuscenes import load_split, read_detections  # noqa: E402
from easypoly.datasets.nuscenes.submission import DEFAULT_META  # noqa: E402
from easypoly.io_utils import atomic_write_json  # noqa: E402
from easypoly.pipeline.scene import SceneInput  # noqa: E402
from easypoly.sim import simulate_world  # noqa: E402
from easypoly.tracker import STAGES, Tracker  # noqa: E402


def add_clutter(scenes: list[SceneInput], per_sample: int, seed: int) -> list[SceneInput]:
    """Each frame plus ``per_sample`` boxes scored 0.01-0.10 around the frame's detections."""
    if per_sample <= 0:
        return scenes
    rng = np.random.default_rng(seed)
    labels = np.array([CLASS_ID[c] for c in NUSCENES_TRACKING_CLASSES if c != "truck"])
    out = []
    for scene in scenes:
        frames = []
        for frame in scene.frames:
            centre = frame.center.mean(axis=0) if len(frame) else np.zeros(3)
            n = per_sample
            junk = Boxes.from_arrays(
                center=centre + np.c_[rng.uniform(-50, 50, (n, 2)), rng.normal(0, 0.5, n)],
                size=rng.uniform(0.5, 5.0, (n, 3)),
                yaw=rng.uniform(-np.pi, np.pi, n),
                velocity=rng.normal(0, 1, (n, 2)),
                score=rng.uniform(0.01, 0.10, n),
                label=rng.choice(labels, n),
            )
            frames.append(Boxes.concat([frame, junk]))
        out.append(SceneInput(scene.name, scene.sample_tokens, scene.timestamps, tuple(frames)))
    return out


def track_all(config, scenes: list[SceneInput]) -> tuple[float, float, dict[str, float]]:
    """Wall and CPU seconds of Tracker.step over every frame, and CPU seconds per stage (CPU
    time, ``time.process_time``: the cores are shared, so wall time per stage is noise)."""
    tracker = Tracker(config, stage_clock=time.process_time)
    start, cpu = time.perf_counter(), time.process_time()
    for scene in scenes:
        tracker.reset()
        for t, boxes in zip(scene.timestamps.tolist(), scene.frames, strict=True):
            tracker.step(t, boxes)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    return wall, cpu, dict(tracker.stage_seconds)


def peak_memory(config, scenes: list[SceneInput]) -> tuple[float, int]:
    """Peak traced Python/numpy allocation (MiB) while tracking, and the peak live tracks."""
    tracker = Tracker(config)
    peak_tracks = 0
    tracemalloc.start()
    for scene in scenes:
        tracker.reset()
        for t, boxes in zip(scene.timestamps.tolist(), scene.frames, strict=True):
            tracker.step(t, boxes)
            peak_tracks = max(peak_tracks, tracker.num_tracks)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20, peak_tracks


def cli_seconds(world, detections: Path, out: Path, config: str, workers: int):
    """Wall and CPU seconds (user + system, the process and its workers) of one
    ``easypoly track`` process, the load average before it, and its own timing line."""
    cmd = [sys.executable, "-m", "easypoly.cli", "track", "--dataroot", str(world.dataroot),
           "--version", world.version, "--split", world.split, "--detections", str(detections),
           "--out", str(out), "--config", config, "--workers", str(workers)]  # fmt: skip
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return wall, cpu, load, done.stderr.strip().splitlines()[-1]


def tracker_table(args, scenes: list[SceneInput], n_frames: int) -> None:
    """The per-preset speed table of the tracker alone (median of ``args.repeat`` runs)."""
    header = ["preset", "frames/s", "ms/frame", "CPU frames/s", "CPU ms/frame"]
    header += [f"{s} CPU ms" for s in STAGES] + ["peak MiB", "peak tracks"]
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|")
    for preset in args.presets:
        config = load_config(preset)
        runs = [track_all(config, scenes) for _ in range(args.repeat)]
        total = statistics.median(r[0] for r in runs)
        cpu = statistics.median(r[1] for r in runs)
        stage_ms = {s: statistics.median(r[2][s] for r in runs) / n_frames * 1e3 for s in STAGES}
        mib, tracks = peak_memory(config, scenes[: max(1, args.scenes // 10)])
        cells = [preset, f"{n_frames / total:.0f}", f"{total / n_frames * 1e3:.3f}"]
        cells += [f"{n_frames / cpu:.0f}", f"{cpu / n_frames * 1e3:.3f}"]
        cells += [f"{stage_ms[s]:.3f}" for s in STAGES] + [f"{mib:.1f}", str(tracks)]
        print("| " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=150)
    parser.add_argument("--samples", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clutter", type=int, default=250, help="extra low-score boxes/sample")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--presets", nargs="+", default=["easypoly", "fastpoly"])
    parser.add_argument("--no-cli", action="store_true", help="skip the end-to-end CLI runs")
    parser.add_argument(
        "--cli-repeat", type=int, default=3, help="runs of each end-to-end row (median shown)"
    )
    parser.add_argument("--no-tracker", action="store_true", help="only the end-to-end CLI runs")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="easypoly-speed-") as tmp:
        tmp = Path(tmp)
        start = time.perf_counter()
        world = simulate_world(tmp / "world", scenes=args.scenes, samples=args.samples,
                               seed=args.seed)  # fmt: skip
        sim_s = time.perf_counter() - start
        split = load_split(world.dataroot, world.version, world.split)
        detections = read_detections(world.detections_path, split)
        scenes = add_clutter(scene_inputs(split, detections), args.clutter, args.seed)
        n_frames = sum(len(s.frames) for s in scenes)
        raw = np.array([len(f) for s in scenes for f in s.frames])
        config0 = load_config(args.presets[0])
        preprocess = Tracker(config0).stages.preprocess
        kept = [len(preprocess(f, 0).boxes) for f in scenes[0].frames]

        # the same detections as a file, for the end-to-end CLI runs
        det_path = tmp / "detections_raw.json"
        if not args.no_cli:
            results = {}
            for scene in scenes:
                for token, f in zip(scene.sample_tokens, scene.frames, strict=True):
                    results[token] = [
                        {"sample_token": token, "translation": c, "size": s,
                         "rotation": q, "velocity": v, "detection_name": NUSCENES_TRACKING_CLASSES[
                             int(lab)], "detection_score": sc, "attribute_name": ""}
                        for c, s, q, v, lab, sc in zip(
                            f.center.tolist(), f.size.tolist(), f.rotation_quaternion().tolist(),
                            f.velocity.tolist(), f.label.tolist(), f.score.tolist(), strict=True)
                    ]  # fmt: skip
            atomic_write_json(det_path, {"meta": DEFAULT_META, "results": results})

        # warm-up: the first frames compile (or load from cache) the numba kernels
        start = time.perf_counter()
        for preset in args.presets:
            track_all(load_config(preset), scenes[:1])
        warm_s = time.perf_counter() - start

        print(f"world: {args.scenes} scenes x {args.samples} samples = {n_frames} frames, "
              f"simulated in {sim_s:.1f} s; raw boxes per sample: mean {raw.mean():.0f}, "
              f"max {raw.max()} ({args.clutter} of them low-score clutter); after score filter "
              f"+ NMS ({args.presets[0]}): mean {np.mean(kept):.0f}")  # fmt: skip
        print(f"load average at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        print(f"import easypoly.tracker: {IMPORT_S * 1e3:.0f} ms; warm-up (first scene of "
              f"each preset, numba compile/cache load): {warm_s:.2f} s; first calls of the "
              f"{len(_numba.compile_seconds)} numba kernels in this process: "
              f"{sum(_numba.compile_seconds.values()):.2f} s; numba "
              f"{'on' if _numba.enabled() else 'off'}")  # fmt: skip
        print()
        if not args.no_tracker:
            tracker_table(args, scenes, n_frames)

        if not args.no_cli:
            print()
            print("end to end, `easypoly track` (process start, read, track, write), median of "
                  f"{args.cli_repeat} runs; CPU: user + system of the process and its workers; "
                  "load: the 1-minute load average before each run:")  # fmt: skip
            print("| preset | workers | seconds | frames/s | runs: wall / CPU s (load) | "
                  "the command's own timing, median run |")  # fmt: skip
            print("|---|---:|---:|---:|---|---|")
            for preset in args.presets:
                for workers in sorted({1, args.workers}):
                    out = tmp / f"out-{preset}-{workers}.json"
                    runs = [cli_seconds(world, det_path, out, preset, workers)
                            for _ in range(args.cli_repeat)]  # fmt: skip
                    median = sorted(runs)[len(runs) // 2]
                    secs, line = median[0], median[3].split(" -> ")[0]
                    each = ", ".join(f"{w:.2f} / {c:.2f} ({a:.1f})" for w, c, a, _ in runs)
                    print(f"| {preset} | {workers} | {secs:.2f} | {n_frames / secs:.0f} | {each} "
                          f"| {line} |")  # fmt: skip
            same = (tmp / "out-easypoly-1.json").read_bytes() == (
                tmp / f"out-easypoly-{args.workers}.json"
            ).read_bytes()
            print(f"\nserial and {args.workers}-worker outputs byte-identical: {same}")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"max RSS of this benchmark process (world and detections included): {rss:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
