"""Metric curves: MOTA, MOTP and recall against the recall threshold per class, runs overlaid.

One line per class in the devkit's colours, as its ``recall_metric_curve`` draws them, from the
fast evaluator's per-threshold data; a second run dashed, a third dotted.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from easypoly.viz._mpl import new_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The curves drawn by default (any key of the evaluator's per-threshold data may be asked for).
DEFAULT_METRICS = ("mota", "motp", "recall")
#: Metrics bounded by 1 (y from 0 to 1) and counts (symmetric-log y), as the devkit scales them.
UNIT_METRICS = frozenset({"amota", "motar", "recall", "mota"})
COUNT_METRICS = frozenset({"mt", "ml", "faf", "tp", "fp", "fn", "ids", "frag"})
LINESTYLES = ("-", "--", ":", "-.")


def metric_curves(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    results: str | os.PathLike[str],
) -> tuple[dict, dict[str, dict[str, np.ndarray]]]:
    """(metrics summary, per-class metric data) of ``results`` from the fast evaluator: for each
    class, (40,) arrays ``confidence``, ``recall_hypo`` and one per metric
    (:func:`easypoly.eval.nuscenes.fast.class_metric_data`)."""
    from easypoly.eval.nuscenes.fast import metrics_from_prepared
    from easypoly.eval.nuscenes.fast_data import prepare

    return metrics_from_prepared(prepare(dataroot, version, split, results))


def curve_points(data: Mapping[str, np.ndarray], metric: str) -> tuple[np.ndarray, np.ndarray]:
    """(recall thresholds, metric values) of one class as the devkit draws them: from the first
    recall threshold the class reaches (its score threshold is not NaN) down to 0.1."""
    valid = np.flatnonzero(~np.isnan(np.asarray(data["confidence"], dtype=np.float64)))
    if not len(valid):
        return np.zeros(0), np.zeros(0)
    first = valid[0]
    return np.asarray(data["recall_hypo"])[first:], np.asarray(data[metric])[first:]


def plot_curves(
    runs: Mapping[str, tuple[dict, Mapping[str, Mapping[str, np.ndarray]]]],
    metrics: Sequence[str] = DEFAULT_METRICS,
    classes: Sequence[str] | None = None,
    dpi: float = 100,
) -> Figure:
    """One panel per metric, the metric against the recall threshold, one line per class in the
    devkit's class colours; ``runs`` maps a run's label to its :func:`metric_curves` (summary,
    per-class data), the first run solid, the next dashed, dotted. Each line is named
    ``"<run>:<class>:<metric>"`` (``get_gid``); the legend gives each run's AMOTA."""
    from matplotlib.lines import Line2D

    from easypoly.eval.nuscenes.fast import MIN_RECALL, tracking_config

    cfg = tracking_config()
    colors, pretty = cfg["tracking_colors"], cfg["pretty_tracking_names"]
    n = len(metrics)
    fig = new_figure(4.2 * n + 1.8, 4.2, dpi=dpi)
    fig.set_layout_engine("constrained")
    axes = fig.subplots(1, n, squeeze=False)[0]
    shown: list[str] = []
    for ax, metric in zip(axes, metrics, strict=True):
        for r, (label, (_, per_class)) in enumerate(runs.items()):
            for cls, data in per_class.items():
                if classes is not None and cls not in classes:
                    continue
                x, y = curve_points(data, metric)
                if not len(x):
                    continue
                (line,) = ax.plot(x, y, color=colors[cls], linestyle=LINESTYLES[r % 4], lw=1.4)
                line.set_gid(f"{label}:{cls}:{metric}")
                if cls not in shown:
                    shown.append(cls)
        ax.axvline(MIN_RECALL, color="grey", linestyle="--", linewidth=0.8)
        ax.set_xlim(0, 1)
        if metric in COUNT_METRICS:
            ax.set_yscale("symlog")
        if metric in UNIT_METRICS:
            ax.set_ylim(0, 1)
        elif metric != "motp":
            ax.set_ylim(bottom=0)
        ax.set_xlabel("recall threshold", fontsize=9)
        ax.set_ylabel(metric.upper(), fontsize=9)
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.tick_params(labelsize=8)
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
    handles = [Line2D([], [], color=colors[c], label=pretty[c]) for c in shown]
    if len(runs) > 1:
        handles += [
            Line2D(
                [],
                [],
                color="black",
                linestyle=LINESTYLES[r % 4],
                label=f"{label} (AMOTA {summary['amota']:.3f})",
            )  # fmt: skip
            for r, (label, (summary, _)) in enumerate(runs.items())
        ]
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    if len(runs) == 1:
        ((label, (summary, _)),) = runs.items()
        title = f"{label}: AMOTA {summary['amota']:.3f}, AMOTP {summary['amotp']:.3f}"
    else:
        title = " vs ".join(runs)
    fig.suptitle(title, fontsize=10)
    return fig
