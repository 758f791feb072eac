"""Text tables and files of nuScenes tracking metrics (the devkit's ``metrics_summary`` format:
``label_metrics[metric][class]`` per class, ``summary[metric]`` overall)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from easypoly.io_utils import atomic_write_text

#: (summary key, column header, is a count) in table order.
TABLE_METRICS: tuple[tuple[str, str, bool], ...] = (
    ("amota", "AMOTA", False),
    ("amotp", "AMOTP", False),
    ("mota", "MOTA", False),
    ("motp", "MOTP", False),
    ("recall", "Recall", False),
    ("ids", "IDS", True),
    ("frag", "FRAG", True),
    ("fp", "FP", True),
    ("fn", "FN", True),
)


def _cell(value: object, count: bool) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{int(round(float(value)))}" if count else f"{float(value):.3f}"


def format_metrics_table(summary: dict) -> str:
    """A fixed-width table of AMOTA, AMOTP, MOTA, MOTP, recall, IDS, FRAG, FP, FN: one row per
    class (``-`` where a class has no ground truth) and an ``overall`` row."""
    label_metrics = summary["label_metrics"]
    classes = list(label_metrics["amota"])
    header = ["class"] + [title for _, title, _ in TABLE_METRICS]
    rows = [
        [name] + [_cell(label_metrics[key][name], count) for key, _, count in TABLE_METRICS]
        for name in classes
    ]
    rows.append(["overall"] + [_cell(summary[key], count) for key, _, count in TABLE_METRICS])
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    rule = "-" * len(line(header))
    return "\n".join([line(header), rule, *map(line, rows[:-1]), rule, line(rows[-1])])


def write_metrics_summary(summary: dict, path: str | os.PathLike[str]) -> Path:
    """Write ``summary`` as the devkit writes ``metrics_summary.json`` (indent 2, NaN kept)."""
    return atomic_write_text(path, json.dumps(summary, indent=2))
