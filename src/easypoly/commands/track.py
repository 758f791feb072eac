"""`easypoly track`: track a nuScenes-format detection file, scene by scene.

Writes the tracking submission to ``--out`` and the resolved configuration beside it
(``<out>.config.yaml``), so that every result can be reproduced.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from concurrent.futures import ThreadPoolExecutor

from easypoly.commands import config_help

log = logging.getLogger("easypoly.track")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the command's options."""
    parser.add_argument("--dataroot", required=True, help="nuScenes-format dataset root")
    parser.add_argument("--version", required=True, help="dataset version, e.g. v1.0-trainval")
    parser.add_argument("--split", required=True, help="split name, e.g. val")
    parser.add_argument("--detections", required=True, help="detection submission JSON")
    parser.add_argument("--out", required=True, help="tracking submission JSON to write")
    parser.add_argument("--config", default="easypoly", help=config_help("easypoly"))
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
        "--workers",
        type=int,
        default=None,
        help="parallel workers (default: 1 on 2 cores or fewer and for small worlds, else cores "
        "- 1; capped at the scenes and the cores, with a note)",
    )
    parser.add_argument("--address", default=None, help="Ray cluster address (--engine ray)")
    parser.add_argument(
        "--ray-timeout",
        type=float,
        default=30.0,
        metavar="SECONDS",
        help="give up reaching the --address cluster after this long (default 30)",
    )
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
    from easypoly import progress
    from easypoly.config import load_config, parse_overrides
    from easypoly.datasets.nuscenes import load_split, read_detections, write_submission
    from easypoly.datasets.nuscenes.submission import config_path_for, warm_up_io
    from easypoly.errors import EasyPolyError
    from easypoly.io_utils import check_input_file, check_output_file
    from easypoly.pipeline.executors import plan_workers, probe_ray_address, run_scenes
    from easypoly.pipeline.scene import assign_global_ids, warm_up

    engine = args.engine or ("serial" if args.workers == 1 else "process")
    if args.address is not None and engine != "ray":
        raise EasyPolyError("--address needs --engine ray")
    if args.workers is not None and args.workers < 1:
        raise EasyPolyError(f"--workers must be at least 1, got {args.workers}")
    if not args.ray_timeout > 0:
        raise EasyPolyError(f"--ray-timeout must be positive, got {args.ray_timeout}")
    # before any work: a run must not fail at its end for want of a place to write
    check_input_file(args.detections, "--detections")
    check_output_file(args.out, "--out")
    check_output_file(config_path_for(args.out), "--out (its config file)")
    if args.address is not None:
        probe_ray_address(args.address, args.ray_timeout)
    overrides = parse_overrides(args.set)
    if args.offline:
        overrides["offline.enabled"] = True
    config = load_config(args.config, overrides)
    log.info("config %s%s", args.config, f" with {len(overrides)} overrides" if overrides else "")
    compile_s = warm_up_io()  # numba's JIT compilation (or cache load): not the reading
    # the tracker's kernels load on a thread while the detections are read (joined before any
    # worker is forked); Ray's workers compile for themselves
    with ThreadPoolExecutor(1, thread_name_prefix="warm-up") as pool:
        warming = pool.submit(warm_up, config) if engine != "ray" else None
        start = time.perf_counter()
        split = load_split(args.dataroot, args.version, args.split)
        log.info("split %s: %d scenes, %d samples", split.name, len(split.scenes),
                 len(split.sample_tokens))  # fmt: skip
        logits = config.preprocess.score_transform == "sigmoid"
        detections = read_detections(args.detections, split, logit_scores=logits)
        read_s = time.perf_counter() - start
        compile_s += warming.result() if warming is not None else 0.0
    scenes = scene_inputs(split, detections)
    n_frames = sum(len(scene.frames) for scene in scenes)
    log.info("read %d detections in %.2f s", sum(map(len, detections.by_sample.values())), read_s)
    workers, note = plan_workers(args.workers, len(scenes), engine, n_frames)
    if note and not args.quiet:
        print(f"easypoly track: note: {note}", file=sys.stderr)
    if engine == "process" and workers == 1:
        engine = "serial"
    log.info("numba warm-up (compilation or cache load) %.2f s; engine %s, %d workers",
             compile_s, engine, workers)  # fmt: skip
    start = time.perf_counter()
    with progress.bar(total=len(scenes), desc="tracking", unit="scene") as bar:
        results = run_scenes(
            config,
            scenes,
            engine=engine,
            workers=workers,
            address=args.address,
            connect_timeout=args.ray_timeout,
            progress=bar.update,
        )
    track_s = time.perf_counter() - start
    tracks = assign_global_ids(results)
    start = time.perf_counter()
    write_submission(args.out, split, tracks, config=config.to_dict())
    write_s = time.perf_counter() - start
    log.info("wrote %s and %s in %.2f s", args.out, config_path_for(args.out), write_s)
    if not args.quiet:
        frames = len(tracks)
        print(
            f"tracked {len(scenes)} scenes, {frames} frames in {track_s:.2f} s "
            f"({frames / max(track_s, 1e-9):.0f} frames/s, engine {engine}"
            f"{f', {workers} workers' if engine == 'process' else ''}); "
            f"read {read_s:.2f} s, numba warm-up {compile_s:.2f} s, wrote {write_s:.2f} s "
            f"-> {args.out}",
            file=sys.stderr,
        )
    return 0
