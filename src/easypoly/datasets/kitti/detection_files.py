"""KITTI detection files (PointRCNN CSVs) and the scale of their scores, decided once per read.

Detection scores: the tracker's score filter, its score update ``1 - (1 - det)(1 - pred)``
and its deletion thresholds expect probabilities. PointRCNN writes raw logits (about -0.9 to
15.7); PV-RCNN, CasA and most OpenPCDet exports write probabilities. The detection readers'
``score`` option (:data:`SCORE_CHOICES`):

- ``"auto"`` (default): scores all in [0, 1] are probabilities and kept; any score outside
  [0, 1] means logits, mapped through the logistic sigmoid. The decision is made once over
  everything one call reads (:func:`read_detection_split`: all sequences and classes of a run),
  so that a file whose logits happen to lie in [0, 1] cannot flip the scale;
- ``"sigmoid"`` (or ``"logit"``): force logits (warns when every score is in [0, 1]);
- ``"probability"``: force probabilities (InputError on a score outside [0, 1]);
- ``"raw"``: keep the values, unchecked.

The sigmoid is strictly increasing, so the ranking of boxes (and thus every ranking-based
metric) is unchanged; a logit threshold ``t`` is the probability ``sigmoid(t)``.

Rows are :class:`~easypoly.datasets.kitti.files.KittiObjects`, angles wrapped as that module
says.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from easypoly.datasets.kitti.files import (
    KittiObjects,
    _check_dimensions,
    _integer,
    _split_rows,
    _to_float,
    _wrap_angles,
)
from easypoly.errors import InputError

#: PointRCNN CSV type id -> KITTI type name.
DETECTION_TYPE_NAMES: dict[int, str] = {1: "Pedestrian", 2: "Car", 3: "Cyclist"}
#: ``score`` options of the detection readers (module docstring); ``"logit"`` = ``"sigmoid"``.
SCORE_CHOICES = ("auto", "sigmoid", "logit", "probability", "raw")


def sigmoid(x: np.ndarray) -> np.ndarray:
    """Logistic function, numerically safe for large |x|."""
    x = np.asarray(x, dtype=np.float64)
    e = np.exp(-np.abs(x))
    return np.where(x >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


@dataclass(frozen=True, slots=True)
class ScoreScale:
    """How the detection scores of one read were interpreted (module docstring).

    scale: ``"logit"`` (mapped through the sigmoid), ``"probability"`` (kept) or ``"raw"``
    (kept, unchecked); requested: the ``score`` option (``"logit"`` is spelled ``"sigmoid"``);
    low, high: range of the scores as written (NaN without rows); count: number of rows.
    """

    scale: str
    requested: str
    low: float
    high: float
    count: int

    def apply(self, objects: KittiObjects) -> KittiObjects:
        """``objects`` with their scores transformed by this scale."""
        if self.scale != "logit":
            return objects
        return replace(objects, score=sigmoid(objects.score))

    def describe(self) -> str:
        """One line, e.g. ``logits (sigmoid applied; detected), range -0.9342..15.73``."""
        what = {
            "logit": "logits (sigmoid applied",
            "probability": "probabilities (kept",
            "raw": "raw values (no transform",
        }[self.scale]
        how = "detected" if self.requested == "auto" else "forced"
        if not self.count:
            return f"{what}; {how}), no detections"
        return f"{what}; {how}), range {self.low:.4g}..{self.high:.4g}"


def _score_scale(parts: list[tuple[Path, np.ndarray]], score: str, where: Path) -> ScoreScale:
    """Decide the scale once over the scores of all ``(file, scores)`` of one read."""
    scores = np.concatenate([s for _, s in parts]) if parts else np.zeros(0)
    low, high = (float(scores.min()), float(scores.max())) if len(scores) else (np.nan, np.nan)
    in_unit = not len(scores) or (low >= 0.0 and high <= 1.0)
    requested = "sigmoid" if score == "logit" else score
    if score == "auto":
        scale = "probability" if in_unit else "logit"
    elif requested == "sigmoid":
        scale = "logit"
        if len(scores) and in_unit:
            warnings.warn(
                f"{where}: score='sigmoid' on scores that all lie in [0, 1] (range "
                f"{low:.4g}..{high:.4g}, {len(scores)} boxes), as probabilities do; the sigmoid "
                "maps them into [0.5, 0.731] (use 'auto' or 'probability' for probabilities)",
                UserWarning,
                stacklevel=3,
            )
    elif score == "probability":
        scale = "probability"
        for file, values in parts:
            bad = (values < 0.0) | (values > 1.0)
            if bad.any():
                row = int(np.nonzero(bad)[0][0])
                raise InputError(
                    f"{file}: data row {row + 1}: score {values[row]:g} is outside [0, 1], "
                    "which score='probability' requires (logits? use 'auto' or 'logit')"
                )
    else:
        scale = "raw"
    return ScoreScale(scale, requested, low, high, len(scores))


def _check_score_choice(score: str) -> None:
    if score not in SCORE_CHOICES:
        raise ValueError(f"score must be one of {', '.join(SCORE_CHOICES)}, got {score!r}")


def _parse_detections(path: Path) -> KittiObjects:
    """One detection CSV with its scores as written (angles wrapped)."""
    rows = _split_rows(path, ",", (15,))
    if not rows:
        return KittiObjects.empty()
    table = _to_float(path, np.array(rows, dtype=object), slice(None), "numbers")
    type_id = _integer(path, table[:, 1], "type")
    bad = ~np.isin(type_id, list(DETECTION_TYPE_NAMES))
    if bad.any():
        row = int(np.nonzero(bad)[0][0])
        raise InputError(f"{path}: data row {row + 1}: unknown type id {type_id[row]} (1, 2 or 3)")
    n = len(rows)
    frame = _integer(path, table[:, 0], "frame")
    if np.any(frame < 0):
        raise InputError(f"{path}: data row {int(np.argmin(frame)) + 1}: negative frame")
    obj_type = np.array([DETECTION_TYPE_NAMES[int(t)] for t in type_id], dtype="<U16")
    _check_dimensions(path, table[:, 7:10])
    alpha, rotation_y = _wrap_angles(obj_type, table[:, 14], table[:, 13])
    return KittiObjects(
        frame=frame,
        track_id=np.full(n, -1, dtype=np.int64),
        obj_type=obj_type,
        truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64),
        alpha=alpha,
        bbox=table[:, 2:6],
        dimensions=table[:, 7:10],
        location=table[:, 10:13],
        rotation_y=rotation_y,
        score=table[:, 6],
    )


def read_detections(path: str | os.PathLike[str], score: str = "auto") -> KittiObjects:
    """Read a PointRCNN detection CSV (``frame,type,x1,y1,x2,y2,score,h,w,l,x,y,z,rot_y,alpha``).

    ``score``: one of :data:`SCORE_CHOICES` (module docstring), decided over this file alone;
    to read a run, use :func:`read_detection_split`. Type ids 1, 2, 3 become Pedestrian, Car,
    Cyclist; angles are wrapped into (-pi, pi].
    """
    _check_score_choice(score)
    path = Path(path)
    objects = _parse_detections(path)
    return _score_scale([(path, objects.score)], score, path).apply(objects)


def read_detection_split(
    root: str | os.PathLike[str],
    sequences: list[str] | tuple[str, ...],
    types: tuple[str, ...] = ("Car", "Pedestrian", "Cyclist"),
    score: str = "auto",
    raw_scores: dict[str, np.ndarray] | None = None,
) -> tuple[dict[str, KittiObjects], ScoreScale]:
    """The detections of several sequences from ``root/<Type>/<seq>.txt`` (a missing file =
    none of that type), with one score scale decided over all of them: ``({seq: rows}, scale)``.

    ``score``: one of :data:`SCORE_CHOICES` (module docstring). ``raw_scores``: a dict that
    receives, per sequence, the scores as written (row-aligned with the rows returned). Raises
    InputError when none of the type folders exists under ``root``, or when a sequence has no
    file in any of them (a wrong folder or seqmap; an empty file stands for no detections).
    """
    _check_score_choice(score)
    root = Path(root)
    if not any((root / t).is_dir() for t in types):
        raise InputError(f"{root}: expected sub-folders {', '.join(types)} of detection files")
    files = {
        seq: [root / t / f"{seq}.txt" for t in types if (root / t / f"{seq}.txt").is_file()]
        for seq in sequences
    }
    absent = [seq for seq, paths in files.items() if not paths]
    if absent:
        shown = ", ".join(absent[:5]) + (f" and {len(absent) - 5} more" if len(absent) > 5 else "")
        raise InputError(
            f"{root}: no detection file for sequence {shown} in {', '.join(types)} "
            "(an empty file stands for a sequence without detections)"
        )
    parsed = {seq: [(f, _parse_detections(f)) for f in paths] for seq, paths in files.items()}
    scale = _score_scale(
        [(f, objects.score) for parts in parsed.values() for f, objects in parts], score, root
    )
    out = {
        seq: KittiObjects.concat([scale.apply(objects) for _, objects in parts])
        for seq, parts in parsed.items()
    }
    if raw_scores is not None:
        for seq, parts in parsed.items():
            raw_scores[seq] = KittiObjects.concat([objects for _, objects in parts]).score
    return out, scale


def read_detection_dir(
    root: str | os.PathLike[str],
    sequence: str,
    types: tuple[str, ...] = ("Car", "Pedestrian", "Cyclist"),
    score: str = "auto",
) -> KittiObjects:
    """All detections of one sequence from ``root/<Type>/<sequence>.txt`` (a missing file =
    none of that type; no file at all is an error).

    ``score`` as in :func:`read_detection_split`, decided over this sequence's files: for
    several sequences of one run use :func:`read_detection_split` (or force the scale it found,
    ``score=scale.scale``). Raises InputError when none of the type folders exists under ``root``.
    """
    return read_detection_split(root, [sequence], types, score)[0][sequence]
