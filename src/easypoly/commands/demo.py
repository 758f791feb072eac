"""`easypoly demo`: simulate a small world, track it, evaluate it, print the metrics table.

Everything happens in a temporary directory (kept with ``--keep DIR``); the fast evaluator is
used when available, the official devkit with ``--official``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

from easypoly.commands import config_help

log = logging.getLogger("easypoly.demo")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the command's options."""
    parser.add_argument("--scenes", type=int, default=10, help="scenes to simulate (default 10)")
    parser.add_argument("--samples", type=int, default=40, help="key frames per scene (default 40)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the world")
    parser.add_argument("--config", default="easypoly", help=config_help("easypoly"))
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set filter.dmm.enabled=false (repeatable)",
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="parallel workers for tracking (default 1)"
    )
    parser.add_argument("--keep", default=None, help="write everything to this directory")
    parser.add_argument("--official", action="store_true", help="evaluate with the nuScenes devkit")


def _evaluate(world, results: Path, out_dir: Path, official: bool) -> tuple[dict, str]:
    """Metrics summary and the name of the evaluator used."""
    if not official:
        try:
            from easypoly.eval.nuscenes.fast import evaluate_fast
        except ImportError:
            official = True
        else:
            summary = evaluate_fast(world.dataroot, world.version, world.split, results, out_dir)
            return summary, "fast evaluator"
    from easypoly.eval.nuscenes.official import evaluate_official

    summary = evaluate_official(world.dataroot, world.version, world.split, results, out_dir)
    return summary, "nuScenes devkit"


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from easypoly import progress
    from easypoly.commands.track import scene_inputs
    from easypoly.config import load_config, parse_overrides
    from easypoly.datasets.nuscenes import load_split, read_detections, write_submission
    from easypoly.datasets.nuscenes.submission import warm_up_io
    from easypoly.eval.nuscenes.report import format_metrics_table
    from easypoly.io_utils import check_output_dir
    from easypoly.pipeline.executors import plan_workers, run_scenes
    from easypoly.pipeline.scene import assign_global_ids, warm_up
    from easypoly.sim import simulate_world

    if args.keep:
        check_output_dir(args.keep, "--keep")  # before any work
    config = load_config(args.config, parse_overrides(args.set))
    with tempfile.TemporaryDirectory(prefix="easypoly-demo-") as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        clock = time.perf_counter
        t0 = clock()
        world = simulate_world(
            root / "world", scenes=args.scenes, samples=args.samples, seed=args.seed
        )
        t1 = clock()
        # numba compiles its kernels on their first call (about a minute on a fresh install,
        # then a fraction of a second from its cache): timed apart from reading and tracking
        compile_s = warm_up_io()
        t1c = clock()
        split = load_split(world.dataroot, world.version, world.split)
        detections = read_detections(world.detections_path, split)
        scenes = scene_inputs(split, detections)
        t2 = clock()
        workers, note = plan_workers(args.workers, len(scenes), "process")
        if note:
            print(f"easypoly demo: note: {note}", file=sys.stderr)
        engine = "serial" if workers == 1 else "process"
        compile_s += warm_up(config, scenes[0] if scenes else None)
        log.info("numba warm-up (compilation or cache load) %.2f s", compile_s)
        t2c = clock()
        with progress.bar(total=len(scenes), desc="tracking", unit="scene") as bar:
            results = run_scenes(
                config, scenes, engine=engine, workers=workers, progress=bar.update
            )
        t3 = clock()
        out = root / "tracks.json"
        write_submission(out, split, assign_global_ids(results), config=config.to_dict())
        t4 = clock()
        summary, evaluator = _evaluate(world, out, root / "eval", args.official)
        t5 = clock()
        frames = len(split.sample_tokens)
        read_s, track_s = t2 - t1c, t3 - t2c
        print(
            f"easypoly demo: {args.scenes} simulated scenes x {args.samples} samples "
            f"(seed {args.seed}), config {args.config!r}, {evaluator}"
        )
        print(format_metrics_table(summary))
        print(
            f"simulate {t1 - t0:.1f} s, read {read_s:.1f} s, numba compile {compile_s:.1f} s, "
            f"track {track_s:.2f} s ({frames / max(track_s, 1e-9):.0f} frames/s), "
            f"write {t4 - t3:.1f} s, evaluate {t5 - t4:.1f} s"
        )
        if args.keep:
            print(f"outputs kept in {root}", file=sys.stderr)
    return 0
