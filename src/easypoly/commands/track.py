"""`easypoly track`: track a nuScenes-format detection file, scene by scene.

Writes the tracking submission to ``--out`` and the resolved configuration beside it
(``<out>.config.yaml``), so that every result can be reproduced.
"""

from __future__ import annotations

import argparse
import sys
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the command's options."""
    parser.add_argument("--dataroot", required=True, help="nuScenes-format dataset root")
    parser.add_argument("--version", required=True, help="dataset version, e.g. v1.0-trainval")
    parser.add_argument("--split", required=True, help="split name, e.g. val")
    parser.add_argument("--detections", required=True, help="detection submission JSON")
    parser.add_argument("--out", required=True, help="tracking submission JSON to write")
    parser.add_argument(
        "--config", default="easypoly", help="preset name or YAML file (default: easypoly)"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set association.matcher=greedy (repeatable)",
    )
    parser.add_argument(
        "--engine",
        choices=("serial", "process", "ray"),
        default=None,
        help="how scenes are run (default: process, or serial with --workers 1)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="parallel workers (default: number of cores)"
    )
    parser.add_argument("--address", default=None, help="Ray cluster address (--engine ray)")
    parser.add_argument(
        "--offline",
        action="store_true",
        help="offline mode (auto-labelling): post-process each whole scene after tracking "
        "(RTS smoothing, gap filling, pruning, track rescoring; easypoly.offline); the same as "
        "--set offline.enabled=true. Not an online result: report its figures separately",
    )
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")


def scene_inputs(split, detections) -> list:
    """One :class:`~easypoly.pipeline.scene.SceneInput` per scene of ``split``, in split order."""
    from easypoly.pipeline.scene import SceneInput

    return [
        SceneInput(
            name=scene.name,
            sample_tokens=tuple(scene.sample_tokens),
            timestamps=scene.timestamps,
            frames=tuple(detections.by_sample[token] for token in scene.sample_tokens),
        )
        for scene in split.scenes
    ]


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from easypoly.config import load_config, parse_overrides
    from easypoly.datasets.nuscenes import load_split, read_detections, write_submission
    from easypoly.pipeline.executors import run_scenes
    from easypoly.pipeline.scene import assign_global_ids

    engine = args.engine or ("serial" if args.workers == 1 else "process")
    if args.address is not None and engine != "ray":
        from easypoly.errors import EasyPolyError

        raise EasyPolyError("--address needs --engine ray")
    overrides = parse_overrides(args.set)
    if args.offline:
        overrides["offline.enabled"] = True
    config = load_config(args.config, overrides)
    start = time.perf_counter()
    split = load_split(args.dataroot, args.version, args.split)
    detections = read_detections(args.detections, split)
    read_s = time.perf_counter() - start
    scenes = scene_inputs(split, detections)
    start = time.perf_counter()
    results = run_scenes(config, scenes, engine=engine, workers=args.workers, address=args.address)
    track_s = time.perf_counter() - start
    tracks = assign_global_ids(results)
    start = time.perf_counter()
    write_submission(args.out, split, tracks, config=config.to_dict())
    write_s = time.perf_counter() - start
    if not args.quiet:
        frames = len(tracks)
        print(
            f"tracked {len(scenes)} scenes, {frames} frames in {track_s:.2f} s "
            f"({frames / max(track_s, 1e-9):.0f} frames/s, engine {engine}); "
            f"read {read_s:.2f} s, wrote {write_s:.2f} s -> {args.out}",
            file=sys.stderr,
        )
    return 0
