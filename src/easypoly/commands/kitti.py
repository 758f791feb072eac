"""`easypoly kitti`: track KITTI tracking sequences and evaluate KITTI result files.

``easypoly kitti track --detections DIR --seqmap FILE --calib DIR --out DIR [--config NAME]``
reads ``DIR/{Car,Pedestrian,Cyclist}/<seq>.txt`` (PointRCNN CSV; ``--score-scale auto`` keeps
probability scores and maps logits through the sigmoid, deciding once over all files), tracks
each sequence of the seqmap at 10 Hz in the ground-plane frame (camera axes permuted, no ego
motion), and writes ``OUT/<seq>.txt`` in the KITTI tracking result format, plus the resolved
configuration as ``OUT/config.yaml``. By default the result files are written as AB3DMOT's are
(the cross-validated ``kitti`` preset's output, see the README): each row's 2D box is that of
the detection last matched to its track (``--box2d projected``: the 3D box projected through
the sequence's P2) and its score is in the detector's scale (``--score-out detector``: the
sigmoid undone where the reader applied it; ``tracker``: the tracker's probabilities).

``--scores track`` writes each track's mean score in all of its rows instead of the score of
each frame (see :func:`easypoly.datasets.kitti.run.track_level_scores`).

``easypoly kitti eval --labels DIR --results DIR --seqmap FILE [--iou 0.25] [--exact-means]``
prints the KITTI 3D MOT figures (AB3DMOT protocol) per class and HOTA for car and pedestrian
(2D boxes).

``easypoly kitti to-nuscenes --labels DIR --detections DIR --seqmap FILE --out DIR`` converts the
seqmap's sequences into a nuScenes-format dataroot (version ``v1.0-kitti``, split
``kitti_<seqmap stem>``) plus ``OUT/detections_<level>.json`` for the levels clean, hard and
model, for ``easypoly track`` / ``eval`` (see :mod:`easypoly.datasets.kitti.nuscenes_export`).

``easypoly kitti crop-view --dataroot DIR --split NAME --results FILE --out FILE`` writes a
tracking submission on such a dataroot without the boxes wholly outside the KITTI camera's view,
where no label can exist, for ``easypoly eval`` and ``--official`` (see
:mod:`easypoly.datasets.kitti.camera_view`).
"""

from __future__ import annotations

import argparse
import sys

from easypoly.commands import config_help


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``track``, ``eval`` and ``to-nuscenes`` sub-commands."""
    from easypoly.datasets.kitti.run import BOX2D_MODES, SCORE_MODES, SCORE_OUTPUTS

    sub = parser.add_subparsers(dest="kitti_command", required=True, metavar="SUBCOMMAND")
    track = sub.add_parser("track", help="track KITTI detections", description=__doc__)
    track.add_argument("--detections", required=True, help="folder with Car/ Pedestrian/ Cyclist/")
    track.add_argument("--seqmap", required=True, help="seqmap file listing the sequences")
    track.add_argument("--calib", required=True, help="folder of <seq>.txt calibration files")
    track.add_argument("--out", required=True, help="folder receiving <seq>.txt result files")
    track.add_argument("--config", default="kitti", help=config_help("kitti"))
    track.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. lifecycle.max_age.car=20 (repeatable)",
    )
    track.add_argument(
        "--scores",
        choices=SCORE_MODES,
        default="frame",
        help="score column: the tracker's score in each frame (default, online), or each "
        "track's mean score, exact in binary (offline; immune to the 3D MOT evaluation's "
        "re-averaging drift)",
    )
    track.add_argument(
        "--box2d",
        choices=BOX2D_MODES,
        default="detection",
        help="2D boxes: the 2D box of the detection last matched to each track (default, as "
        "AB3DMOT's result files; the cross-validated kitti preset's choice), or projected from "
        "the 3D boxes",
    )
    track.add_argument(
        "--score-out",
        choices=SCORE_OUTPUTS,
        default="detector",
        help="scale of the written scores: the detector's (default: the sigmoid undone where "
        "--score-scale applied it, PointRCNN's logits bit for bit, as AB3DMOT writes them), or "
        "the tracker's (probabilities); row by row, so the frame column stays online",
    )
    track.add_argument(
        "--score-scale",
        choices=("auto", "logit", "probability", "raw"),
        default="auto",
        help="detection scores: auto (default) keeps them when all lie in [0, 1] "
        "(probabilities) and maps them through the sigmoid otherwise (logits, e.g. PointRCNN); "
        "logit / probability force either; raw keeps them unchecked",
    )
    track.add_argument(
        "--offline",
        action="store_true",
        help="offline mode (auto-labelling): post-process each whole scene after tracking "
        "(RTS smoothing, gap filling, pruning, track rescoring; easypoly.offline); the same as "
        "--set offline.enabled=true. Not an online result: report its figures separately",
    )
    track.add_argument("--quiet", action="store_true", help="print nothing on success")

    ev = sub.add_parser("eval", help="KITTI 3D MOT and HOTA metrics", description=__doc__)
    ev.add_argument("--labels", required=True, help="folder of label_02 <seq>.txt files")
    ev.add_argument("--results", required=True, help="folder of result <seq>.txt files")
    ev.add_argument("--seqmap", required=True, help="seqmap file listing the sequences")
    ev.add_argument("--iou", type=float, default=0.25, help="3D IoU threshold (default 0.25)")
    ev.add_argument(
        "--classes",
        default="car,pedestrian,cyclist",
        help="comma-separated classes (default: car,pedestrian,cyclist)",
    )
    ev.add_argument("--no-hota", action="store_true", help="skip the HOTA (2D) figures")
    ev.add_argument(
        "--hota-min-score",
        action="append",
        default=[],
        metavar="CLASS=SCORE",
        help="HOTA only on tracks whose mean score is at least SCORE, e.g. car=0.93 "
        "(repeatable; pick it on train, e.g. its best-MOTA threshold)",
    )
    ev.add_argument(
        "--exact-means",
        action="store_true",
        help="keep each track's first mean score at every threshold (the reference re-averages "
        "the averaged scores, whose rounding can drop a track at its own threshold)",
    )
    ev.add_argument("--out-metrics", default=None, help="write all figures as JSON here")

    nus = sub.add_parser(
        "to-nuscenes",
        help="KITTI labels + detections -> nuScenes-format dataroot and detection files",
        description=__doc__,
    )
    nus.add_argument("--labels", required=True, help="folder of label_02 <seq>.txt files")
    nus.add_argument(
        "--detections",
        default=None,
        help="PointRCNN folder with Car/ Pedestrian/ Cyclist/ (needed by levels clean and hard)",
    )
    nus.add_argument("--seqmap", required=True, help="seqmap file listing the sequences")
    nus.add_argument("--out", required=True, help="dataroot folder to write")
    nus.add_argument(
        "--rate", type=int, default=2, help="key frames per second: 2 (default, nuScenes) or 10"
    )
    nus.add_argument(
        "--phase",
        type=int,
        default=0,
        help="KITTI frame of each sequence's first key frame, 0 (default) to 10/rate - 1: "
        "another phase is another draw of the same trajectories at the same rate",
    )
    nus.add_argument(
        "--scene-samples",
        type=int,
        default=40,
        help="key frames per scene (default 40); a last chunk under a quarter of it is merged",
    )
    nus.add_argument(
        "--levels",
        nargs="+",
        default=None,
        metavar="LEVEL",
        help="detection levels to write: clean, hard, model (default: all)",
    )
    nus.add_argument("--seed", type=int, default=0, help="seed of hard and model (default 0)")
    nus.add_argument("--version", default=None, help="table version (default v1.0-kitti)")
    nus.add_argument("--split", default=None, help="split name (default kitti_<seqmap stem>)")
    nus.add_argument(
        "--ego-motion",
        choices=("labels", "none"),
        default="labels",
        help="labels (default): a world frame from ego poses estimated from the labels, so "
        "parked cars stand still; none: every sample in its own camera frame",
    )
    nus.add_argument(
        "--velocity",
        choices=("truth", "none"),
        default="truth",
        help="truth (default): clean and hard boxes get their object's velocity plus detector-"
        "like noise (PointRCNN estimates none); none: velocity 0",
    )

    crop = sub.add_parser(
        "crop-view",
        help="drop the tracks outside the camera's view of a KITTI-derived submission",
        description=__doc__,
    )
    crop.add_argument("--dataroot", required=True, help="dataroot of easypoly kitti to-nuscenes")
    crop.add_argument("--version", default=None, help="table version (default v1.0-kitti)")
    crop.add_argument("--split", required=True, help="split name, e.g. kitti_val")
    crop.add_argument("--results", required=True, help="tracking submission (JSON) to crop")
    crop.add_argument("--out", required=True, help="cropped submission to write")


def run(args: argparse.Namespace) -> int:
    """Run the chosen sub-command."""
    commands = {
        "track": _track,
        "eval": _eval,
        "to-nuscenes": _to_nuscenes,
        "crop-view": _crop_view,
    }
    return commands[args.kitti_command](args)


def _crop_view(args: argparse.Namespace) -> int:
    from easypoly.datasets.kitti.camera_view import crop_samples
    from easypoly.datasets.kitti.nuscenes_export import VERSION
    from easypoly.datasets.nuscenes import load_split, read_submission, write_submission
    from easypoly.io_utils import check_input_file, check_output_file

    check_input_file(args.results, "--results")
    check_output_file(args.out, "--out")
    split = load_split(args.dataroot, args.version or VERSION, args.split)
    submission = read_submission(args.results, split)
    cropped = crop_samples(submission.by_sample, split)
    before = sum(len(t) for t in submission.by_sample.values())
    after = sum(len(t) for t in cropped.values())
    write_submission(args.out, split, cropped, meta=submission.meta or None)
    print(f"{after} of {before} boxes in the camera's view -> {args.out}")
    return 0


def _to_nuscenes(args: argparse.Namespace) -> int:
    from easypoly.datasets.kitti.nuscenes_export import LEVELS, VERSION, export_benchmark
    from easypoly.io_utils import check_output_dir

    check_output_dir(args.out, "--out")  # before any work
    summary = export_benchmark(
        args.labels,
        args.seqmap,
        args.out,
        detections_dir=args.detections,
        rate=args.rate,
        phase=args.phase,
        scene_samples=args.scene_samples,
        levels=tuple(args.levels or LEVELS),
        seed=args.seed,
        version=args.version or VERSION,
        split=args.split,
        ego_motion=args.ego_motion,
        velocity=args.velocity,
    )
    print(f"dataroot {summary.dataroot}, version {summary.version}, split {summary.split}")
    print(f"{summary.scenes} scenes, {summary.samples} samples at {args.rate} Hz")
    for name, count in summary.boxes.items():
        print(
            f"  {name:<11}{count:7d} boxes, {100 * summary.no_points[name]:5.1f} % without "
            f"points, {100 * summary.beyond_range[name]:5.1f} % beyond the class range"
        )
    for level, (path, count) in summary.detections.items():
        print(f"  {level:<11}{count:7d} detections -> {path}")
    return 0


def _track(args: argparse.Namespace) -> int:
    import warnings
    from pathlib import Path

    from easypoly.config import load_config, parse_overrides
    from easypoly.datasets.kitti.run import load_split_inputs, track_split
    from easypoly.io_utils import check_output_dir

    check_output_dir(args.out, "--out")  # before any work
    overrides = parse_overrides(args.overrides)
    if args.offline:
        overrides["offline.enabled"] = True
    config = load_config(args.config, overrides, default_base="kitti")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        inputs = load_split_inputs(args.detections, args.seqmap, args.calib, args.score_scale)
    for warning in caught:
        print(f"easypoly kitti track: warning: {warning.message}", file=sys.stderr)
    out = Path(args.out)
    _, run_info = track_split(  # writes the results and config.yaml together at the end
        config, inputs, out, scores=args.scores, box2d=args.box2d, score_out=args.score_out
    )
    if not args.quiet:
        print(
            f"tracked {len(run_info.sequences)} sequences, {run_info.frames} frames in "
            f"{run_info.seconds:.2f} s ({run_info.fps:.0f} frames/s); scores: "
            f"{inputs.score_scale.describe()}; results in {out}"
        )
    return 0


def format_table(mot: dict[str, dict], hota: dict[str, dict], iou: float) -> str:
    """Text table of the figures (percentages, counts as integers)."""
    cols = ("sAMOTA", "AMOTA", "AMOTP", "MOTA", "MOTP", "IDS", "FRAG", "FP", "FN")
    lines = [
        f"KITTI 3D MOT (3D IoU >= {iou:g})",
        f"{'class':<11}" + "".join(f"{c:>9}" for c in cols),
    ]
    for cls, res in mot.items():
        cells = [_cell(res[c], 2) for c in cols]
        lines.append(f"{cls:<11}" + "".join(cells))
    if hota:
        hcols = ("HOTA", "DetA", "AssA", "LocA", "MOTA", "MOTP", "IDSW", "IDF1")
        lines += ["", "HOTA (2D boxes, Kitti2DBox protocol)"]
        lines.append(f"{'class':<11}" + "".join(f"{c:>9}" for c in hcols))
        for cls, res in hota.items():
            cells = [_cell(res[c], 3) for c in hcols]
            lines.append(f"{cls:<11}" + "".join(cells))
    return "\n".join(lines)


def _cell(value: float | int, digits: int) -> str:
    """A percentage, ``n/a`` for NaN (a rate without ground truth), or an integer count."""
    if not isinstance(value, float):
        return f"{value:9d}"
    return f"{'n/a':>9}" if value != value else f"{100 * value:9.{digits}f}"


def _eval(args: argparse.Namespace) -> int:
    from pathlib import Path

    from easypoly.datasets.kitti import read_seqmap
    from easypoly.datasets.kitti.run import INCOMPLETE_MARKER, confident_tracks
    from easypoly.errors import EasyPolyError
    from easypoly.eval.kitti.hota import DISTRACTORS, evaluate_sequences, load_pairs
    from easypoly.eval.kitti.mot import evaluate_class
    from easypoly.eval.kitti.prepare import CLASS_RULES
    from easypoly.io_utils import atomic_write_json, check_output_file

    if args.out_metrics:
        check_output_file(args.out_metrics, "--out-metrics")
    marker = Path(args.results) / INCOMPLETE_MARKER
    if marker.exists():
        raise EasyPolyError(
            f"--results {args.results}: {marker} says a `kitti track` run was killed while "
            "writing this folder; its files may mix two runs: track again"
        )
    classes = tuple(c.strip() for c in args.classes.split(",") if c.strip())
    unknown = [c for c in classes if c not in CLASS_RULES]
    if unknown or not classes:
        raise EasyPolyError(f"--classes: unknown {unknown}; known: {', '.join(CLASS_RULES)}")
    if not 0.0 < args.iou <= 1.0:
        raise EasyPolyError(f"--iou must be in (0, 1], got {args.iou}")
    min_score = _hota_min_scores(args.hota_min_score)
    seqmap = read_seqmap(args.seqmap)
    labels, results = load_pairs(args.labels, args.results, seqmap)
    mot = {
        c: evaluate_class(labels, results, seqmap, c, args.iou, exact_means=args.exact_means)
        for c in classes
    }
    hota = {}
    if not args.no_hota:
        kept = {s: confident_tracks(r, min_score) for s, r in results.items()}
        hota = {c: evaluate_sequences(labels, kept, seqmap, c) for c in classes if c in DISTRACTORS}
    for c in classes:  # rates without ground truth are undefined: n/a, null in --out-metrics
        if mot[c]["n_gt"] == 0:
            print(
                f"easypoly kitti eval: warning: no {c} ground truth in these sequences: its "
                "rates are undefined (n/a)",
                file=sys.stderr,
            )
            if c in hota:
                hota[c] = {
                    k: float("nan") if isinstance(v, float) else v for k, v in hota[c].items()
                }
    print(format_table(mot, hota, args.iou), file=sys.stdout)
    if args.out_metrics:
        atomic_write_json(
            args.out_metrics,
            {
                "iou_threshold": args.iou,
                "exact_means": args.exact_means,
                "hota_min_score": args.hota_min_score,
                "kitti_3d_mot": mot,
                "hota": hota,
            },
            True,
        )
    return 0


def _hota_min_scores(items: list[str]) -> dict[str, float]:
    """``["car=0.9", ...]`` -> ``{"Car": 0.9, ...}`` (KITTI type names)."""
    from easypoly.datasets.kitti import CLASS_TO_KITTI_TYPE
    from easypoly.errors import EasyPolyError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        kitti_type = CLASS_TO_KITTI_TYPE.get(name.strip()) if sep else None
        try:
            score = float(value)
        except ValueError:
            score = None
        if kitti_type is None or score is None:
            raise EasyPolyError(
                f"--hota-min-score {item!r}: expected CLASS=SCORE with CLASS one of "
                f"{', '.join(CLASS_TO_KITTI_TYPE)}"
            )
        out[kitti_type] = score
    return out
