"""``easypoly simulate``: write a synthetic nuScenes-format world and its detections."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the command's options."""
    parser.add_argument("--out", required=True, help="dataroot folder to write")
    parser.add_argument("--scenes", type=int, default=10, help="number of scenes (default 10)")
    parser.add_argument(
        "--samples", type=int, default=40, help="key frames per scene at 2 Hz (default 40 = 20 s)"
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--detector",
        default="centerpoint",
        help="detector profile: centerpoint (default, nuScenes-like), kitti (PointRCNN-like), "
        "or the path of a profile JSON",
    )
    parser.add_argument(
        "--density", type=float, default=1.0, help="scale of the number of agents (default 1.0)"
    )
    parser.add_argument(
        "--version", default="v1.0-synth", help="table version (default v1.0-synth)"
    )
    parser.add_argument("--split", default="synth_val", help="split name (default synth_val)")


def run(args: argparse.Namespace) -> int:
    """Simulate and print where the dataroot and detections were written."""
    import time

    from easypoly.io_utils import check_output_dir
    from easypoly.sim import simulate_world

    check_output_dir(args.out, "--out")  # before any work
    start = time.perf_counter()
    world = simulate_world(
        args.out,
        scenes=args.scenes,
        samples=args.samples,
        seed=args.seed,
        detector=args.detector,
        density=args.density,
        version=args.version,
        split=args.split,
    )
    seconds = time.perf_counter() - start
    print(f"dataroot:   {world.dataroot}")
    print(f"version:    {world.version}")
    print(f"split:      {world.split}")
    print(f"detections: {world.detections_path}")
    print(
        f"{args.scenes} scenes x {args.samples} samples, detector {args.detector}, {seconds:.1f} s"
    )
    return 0
