"""``easypoly viz``: pictures of tracking results as PNG, GIF or MP4 (the ``viz`` extra).

Bird's-eye views, error views, per-scene error summaries and metric curves (matplotlib).

``easypoly viz bev --dataroot D --version V --split S --results R --scene NAME --out F.png``
draws one frame (``--frame K``) of a scene; ``--out F.gif`` (or ``.mp4`` with ffmpeg) animates
the scene (``--frames A:B``). ``--kitti --results DIR --labels DIR --scene 0001`` reads KITTI
result / label files instead (camera ground-plane frame).

``easypoly viz errors ...`` marks false positives, misses and identity switches as the fast
evaluator counts them at each class's best-MOTA threshold; ``easypoly viz summary ...`` ranks
the scenes by those errors (worst first); ``easypoly viz curves ... [--compare A B]`` plots
MOTA, MOTP and recall against the recall threshold per class for one run or two.
"""

from __future__ import annotations

import argparse
from pathlib import Path

ANIMATIONS = (".gif", ".mp4")


def _nuscenes_inputs(parser: argparse.ArgumentParser, required: bool = True) -> None:
    parser.add_argument("--dataroot", required=required, help="nuScenes-format dataroot")
    parser.add_argument("--version", required=required, help="dataset version, e.g. v1.0-synth")
    parser.add_argument("--split", required=required, help="split name, e.g. synth_val")


def _scene_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default="0", help="scene name or index in the split (default 0)")
    parser.add_argument(
        "--frame", type=int, default=0, help="frame (0-based) of a .png picture (default 0)"
    )
    parser.add_argument(
        "--frames", default=None, help="A:B, the frames (0-based, B excluded) of an animation"
    )
    parser.add_argument(
        "--radius", type=float, default=50.0,
        help="half-side (m) of the view about the ego (default 50; 0: the whole scene)",
    )  # fmt: skip
    parser.add_argument("--fps", type=float, default=2.0, help="animation frame rate (default 2)")
    parser.add_argument("--dpi", type=float, default=None, help="resolution (default 100, GIF 80)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="picture to write (.png; .gif / .mp4)")
    parser.add_argument("--classes", nargs="+", default=None, help="classes to show (default: all)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``bev``, ``errors``, ``summary`` and ``curves`` sub-commands."""
    sub = parser.add_subparsers(dest="viz_command", required=True, metavar="SUBCOMMAND")
    bev = sub.add_parser(
        "bev", help="bird's-eye view of a scene: tracks, trails, ground truth, ego",
        description="Bird's-eye view of a scene's tracks (colour = track id), their trails, the "
        "ground truth and the ego pose: one frame as .png, the scene as .gif / .mp4.",
    )  # fmt: skip
    _nuscenes_inputs(bev, required=False)
    bev.add_argument("--results", default=None, help="tracking results (submission JSON; KITTI "
                     "with --kitti: a result folder or <seq>.txt)")  # fmt: skip
    bev.add_argument("--kitti", action="store_true", help="read KITTI result / label files")
    bev.add_argument("--labels", default=None, help="KITTI label_02 folder or file (--kitti)")
    bev.add_argument(
        "--gt", choices=("under", "beside", "none"), default="under",
        help="ground truth under the tracks (default), in a panel beside them, or none",
    )  # fmt: skip
    bev.add_argument("--trail", type=int, default=10, help="past positions shown (default 10)")
    bev.add_argument(
        "--min-score", type=float, default=0.0, help="hide track boxes scored below (default 0)"
    )
    bev.add_argument("--ids", action="store_true", help="write the track ids beside the boxes")
    _scene_options(bev)
    _common(bev)

    errors = sub.add_parser(
        "errors", help="false positives, misses and ID switches of a scene's frames",
        description="The fast evaluator's verdict on each box of a scene's frames at each "
        "class's best-MOTA threshold: false positives, misses, identity switches, and the "
        "scene's errors per frame.",
    )  # fmt: skip
    _nuscenes_inputs(errors)
    errors.add_argument("--results", required=True, help="tracking-submission JSON")
    _scene_options(errors)
    _common(errors)

    summary = sub.add_parser(
        "summary", help="per-scene error summary page, worst scenes first",
        description="FP / FN / IDS of every scene at each class's best-MOTA threshold, worst "
        "scenes first, with the errors of each of their frames.",
    )  # fmt: skip
    _nuscenes_inputs(summary)
    summary.add_argument("--results", required=True, help="tracking-submission JSON")
    summary.add_argument("--top", type=int, default=20, help="scenes shown (default 20)")
    summary.add_argument("--dpi", type=float, default=100, help="resolution (default 100)")
    _common(summary)

    curves = sub.add_parser(
        "curves", help="MOTA / MOTP / recall against the recall threshold per class",
        description="Per-class metric curves against the recall threshold, as the devkit "
        "plots them, for one run (--results) or two overlaid (--compare A B).",
    )  # fmt: skip
    _nuscenes_inputs(curves)
    runs = curves.add_mutually_exclusive_group(required=True)
    runs.add_argument("--results", help="tracking-submission JSON")
    runs.add_argument("--compare", nargs=2, metavar=("A", "B"), help="two submissions to overlay")
    curves.add_argument(
        "--names", nargs="+", default=None, help="run names in the legend (default: file stems)"
    )
    curves.add_argument(
        "--metrics", nargs="+", default=["mota", "motp", "recall"],
        help="per-threshold metrics to plot (default mota motp recall)",
    )  # fmt: skip
    curves.add_argument("--dpi", type=float, default=100, help="resolution (default 100)")
    _common(curves)


def run(args: argparse.Namespace) -> int:
    """Run the chosen sub-command."""
    from easypoly.classes import CLASS_ID
    from easypoly.errors import InputError
    from easypoly.viz._mpl import require

    require()
    unknown = [c for c in args.classes or () if c not in CLASS_ID]
    if unknown:
        raise InputError(f"--classes {unknown[0]!r}: one of {', '.join(CLASS_ID)}")
    commands = {"bev": _bev, "errors": _errors, "summary": _summary, "curves": _curves}
    return commands[args.viz_command](args)


def _frames(spec: str | None, n: int) -> list[int] | None:
    from easypoly.errors import InputError

    if spec is None:
        return None
    try:
        a, _, b = spec.partition(":")
        chosen = range(n)[slice(int(a) if a else None, int(b) if b else None)]
    except ValueError:
        raise InputError(f"--frames {spec!r}: expected A:B (0-based, B excluded)") from None
    return list(chosen)


def _kind(args: argparse.Namespace) -> str:
    from easypoly.errors import InputError

    suffix = Path(args.out).suffix.lower()
    if suffix == ".png":
        if getattr(args, "frames", None) is not None:
            raise InputError("--frames makes an animation: write a .gif or .mp4")
        return "png"
    if suffix in ANIMATIONS and hasattr(args, "frames"):
        return "animation"
    allowed = ".png, .gif or .mp4" if hasattr(args, "frames") else ".png"
    raise InputError(f"--out {args.out}: write a {allowed} file")


def _load_scene(args: argparse.Namespace):
    from easypoly.errors import InputError
    from easypoly.viz.scene import load_kitti_sequence, load_nuscenes_scene

    if args.kitti:
        if args.dataroot:
            raise InputError("--kitti reads result / label files: no --dataroot")
        return load_kitti_sequence(args.results, args.scene, args.labels)
    if not (args.dataroot and args.version and args.split):
        raise InputError("a nuScenes-format scene needs --dataroot, --version and --split")
    return load_nuscenes_scene(args.dataroot, args.version, args.split, args.results, args.scene)


def _radius(args: argparse.Namespace) -> float | None:
    return None if args.radius <= 0 else args.radius


def _bev(args: argparse.Namespace) -> int:
    from easypoly.viz._mpl import save_png
    from easypoly.viz.animate import animate_scene
    from easypoly.viz.bev import plot_frame

    kind = _kind(args)
    scene = _load_scene(args).select(args.classes, args.min_score)
    view = {"gt": args.gt, "trail": args.trail, "radius": _radius(args), "show_ids": args.ids}
    if kind == "png":
        fig = plot_frame(scene, args.frame, dpi=args.dpi or 100, **view)
        path = save_png(fig, args.out)
        what = f"frame {args.frame}: {len(scene.tracks[args.frame])} tracks"
    else:
        frames = _frames(args.frames, len(scene))
        path = animate_scene(scene, args.out, frames=frames, fps=args.fps, dpi=args.dpi or 80,
                             progress=not args.no_progress, **view)  # fmt: skip
        what = f"{len(frames) if frames is not None else len(scene)} frames"
    print(f"{path}: bird's-eye view of {scene.name}, {what}")
    return 0


def _errors(args: argparse.Namespace) -> int:
    from easypoly.viz._mpl import save_png
    from easypoly.viz.animate import animate_errors
    from easypoly.viz.errors import error_figure
    from easypoly.viz.outcomes import split_errors

    kind = _kind(args)
    errors = split_errors(args.dataroot, args.version, args.split, args.results, args.classes)
    if kind == "png":
        fig, view = error_figure(errors, args.scene, radius=_radius(args), dpi=args.dpi or 100)
        view.draw(args.frame)
        path = save_png(fig, args.out)
        c = view.counts(args.frame)
        what = f"frame {args.frame}: FP {c['fp']}, FN {c['fn']}, IDS {c['ids']}"
        name = view.name
    else:
        from easypoly.viz.scene import scene_index

        s = scene_index(errors.scene_names, args.scene)
        frames = _frames(args.frames, len(errors.scene_frames(s)))
        path = animate_errors(errors, s, args.out, frames=frames, fps=args.fps,
                              dpi=args.dpi or 80, progress=not args.no_progress,
                              radius=_radius(args))  # fmt: skip
        name, what = errors.scene_names[s], "animated"
    print(f"{path}: error view of {name}, {what}")
    return 0


def _summary(args: argparse.Namespace) -> int:
    from easypoly.viz._mpl import save_png
    from easypoly.viz.errors import plot_error_summary
    from easypoly.viz.outcomes import split_errors

    _kind(args)
    errors = split_errors(args.dataroot, args.version, args.split, args.results, args.classes)
    path = save_png(plot_error_summary(errors, top=args.top, dpi=args.dpi), args.out)
    worst = errors.worst_scenes()[0]
    print(f"{path}: error summary of {len(errors.scene_names)} scenes, worst "
          f"{errors.scene_names[worst]}")  # fmt: skip
    return 0


def _curves(args: argparse.Namespace) -> int:
    from easypoly.errors import InputError
    from easypoly.eval.nuscenes.fast import THRESHOLD_METRICS
    from easypoly.viz._mpl import save_png
    from easypoly.viz.curves import metric_curves, plot_curves

    _kind(args)
    files = [args.results] if args.results else list(args.compare)
    names = args.names or [Path(f).stem for f in files]
    if len(names) != len(files) or len(set(names)) != len(names):
        raise InputError(f"--names: give {len(files)} different names, one per run")
    bad = [m for m in args.metrics if m not in THRESHOLD_METRICS]
    if bad:
        raise InputError(f"--metrics {bad[0]!r}: one of {', '.join(THRESHOLD_METRICS)}")
    runs = {
        name: metric_curves(args.dataroot, args.version, args.split, f)
        for name, f in zip(names, files, strict=True)
    }
    fig = plot_curves(runs, metrics=args.metrics, classes=args.classes, dpi=args.dpi)
    path = save_png(fig, args.out)
    amota = ", ".join(f"{n} AMOTA {s['amota']:.3f}" for n, (s, _) in runs.items())
    print(f"{path}: {' / '.join(args.metrics)} curves; {amota}")
    return 0
