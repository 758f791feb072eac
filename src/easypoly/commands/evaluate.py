"""``easypoly eval``: nuScenes tracking metrics of a submission."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the command's options."""
    parser.add_argument("--dataroot", required=True, help="nuScenes-format dataroot")
    parser.add_argument("--version", required=True, help="dataset version, e.g. v1.0-trainval")
    parser.add_argument("--split", required=True, help="split name, e.g. val or a splits.json one")
    parser.add_argument("--results", required=True, help="tracking-submission JSON")
    parser.add_argument(
        "--out-metrics", default=None, help="write the metrics_summary.json-format summary here"
    )
    parser.add_argument(
        "--official",
        action="store_true",
        help="use the official nuscenes-devkit evaluation (needs the 'nuscenes' extra)",
    )


def compute_metrics(
    dataroot: str, version: str, split: str, results: str, *, official: bool
) -> tuple[str, dict]:
    """The one place that picks the backend; returns (backend name, metrics summary).

    The default is easypoly's fast evaluator (same figures); ``official`` runs the devkit.
    """
    import tempfile

    if not official:
        from easypoly.eval.nuscenes.fast import evaluate_fast

        return "easypoly fast evaluator", evaluate_fast(dataroot, version, split, results)

    from easypoly.eval.nuscenes.official import evaluate_official

    with tempfile.TemporaryDirectory(prefix="easypoly-eval-") as work:
        return "official nuScenes devkit", evaluate_official(
            dataroot, version, split, results, work
        )


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the table, optionally write the summary."""
    from easypoly.eval.nuscenes.report import format_metrics_table, write_metrics_summary
    from easypoly.io_utils import check_input_file, check_output_file

    check_input_file(args.results, "--results", must_exist=False)  # the reader names a missing one
    if args.out_metrics:  # before the evaluation, not after it
        check_output_file(args.out_metrics, "--out-metrics")
    backend, summary = compute_metrics(
        args.dataroot, args.version, args.split, args.results, official=args.official
    )
    print(f"nuScenes tracking metrics ({backend}), split {args.split!r}")
    print(format_metrics_table(summary))
    if args.out_metrics:
        write_metrics_summary(summary, args.out_metrics)
        print(f"metrics written to {args.out_metrics}")
    return 0
