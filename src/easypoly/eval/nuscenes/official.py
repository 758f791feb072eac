"""The official nuScenes tracking evaluation (nuscenes-devkit 1.2.0 ``TrackingEval``).

Needs the ``nuscenes`` extra (devkit, motmetrics, pandas), imported only when called. The
submission is validated first with :func:`~easypoly.datasets.nuscenes.read_submission`, so bad
files fail with a message naming the sample and record instead of a bare devkit assertion.
"""

from __future__ import annotations

import os
from pathlib import Path

from easypoly.datasets.nuscenes.submission_reader import read_submission
from easypoly.datasets.nuscenes.tables import PREDEFINED_SPLITS, custom_splits, load_split
from easypoly.errors import InputError, MissingExtraError

#: The devkit's tracking-evaluation configuration.
CONFIG_NAME = "tracking_nips_2019"

#: Version-name suffix the devkit requires for each predefined split.
_PREDEFINED_VERSION_SUFFIX = {
    "train": "trainval",
    "val": "trainval",
    "train_detect": "trainval",
    "train_track": "trainval",
    "mini_train": "mini",
    "mini_val": "mini",
    "test": "test",
}


def _check_split(dataroot: Path, version: str, split: str) -> None:
    """Reject the split settings under which the devkit would evaluate something else or crash."""
    if split not in PREDEFINED_SPLITS:
        return
    if split in custom_splits(dataroot, version):
        raise InputError(
            f"{dataroot / version / 'splits.json'} defines split {split!r}, but the devkit always "
            "uses its own scene list for that official name: give the custom split another name"
        )
    suffix = _PREDEFINED_VERSION_SUFFIX[split]
    if not version.endswith(suffix):
        raise InputError(
            f"the devkit evaluates split {split!r} only on a version ending in {suffix!r}, "
            f"not {version!r}"
        )


def _import_devkit():
    try:
        import motmetrics  # noqa: F401  (the devkit's tracking eval needs it, undeclared)
        import pandas  # noqa: F401
        from nuscenes.eval.common.config import config_factory
        from nuscenes.eval.tracking.evaluate import TrackingEval
    except ImportError:
        raise MissingExtraError("nuscenes", "the official nuScenes tracking evaluation") from None
    return config_factory, TrackingEval


def evaluate_official(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    results_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    verbose: bool = False,
) -> dict:
    """Run the devkit's tracking evaluation; return its ``metrics_summary`` dict.

    The devkit writes ``metrics_summary.json`` and ``metrics_details.json`` to ``out_dir``.
    Custom splits are read from ``<dataroot>/<version>/splits.json`` (as the devkit does).
    """
    config_factory, tracking_eval = _import_devkit()
    dataroot = Path(dataroot)
    _check_split(dataroot, version, split)
    # the devkit asserts on samples outside a predefined split and ignores them on a custom one
    custom = split not in PREDEFINED_SPLITS
    read_submission(results_path, load_split(dataroot, version, split), ignore_other_samples=custom)
    evaluator = tracking_eval(
        config=config_factory(CONFIG_NAME),
        result_path=str(results_path),
        eval_set=split,
        output_dir=str(out_dir),
        nusc_version=version,
        nusc_dataroot=str(dataroot),
        verbose=verbose,
    )
    return evaluator.main(render_curves=False)
