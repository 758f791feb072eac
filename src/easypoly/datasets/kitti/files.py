"""KITTI tracking text files: seqmaps, labels, PointRCNN detection CSVs, tracking results.

Every reader returns :class:`KittiObjects`, one structure-of-arrays type for all three row
kinds, in the file's row order. Geometry stays in the rectified camera frame of the file
(x right, y down, z forward; ``location`` is the *bottom* centre; ``rotation_y`` about camera y);
:mod:`easypoly.datasets.kitti.frames` converts to the tracker's ground-plane frame.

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

Angles: every reader wraps ``rotation_y`` and ``alpha`` into (-pi, pi] (KITTI's range; values
already in it are kept bit for bit), except KITTI's placeholders: ``alpha`` -10 and the angles
of ``DontCare`` rows stay as written. (:func:`easypoly.boxes.wrap_angle`, used by the
frame conversion, gives [-pi, pi): the two differ only at -pi, the same heading.)
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from easypoly.errors import InputError
from easypoly.io_utils import atomic_write_text

#: PointRCNN CSV type id -> KITTI type name.
DETECTION_TYPE_NAMES: dict[int, str] = {1: "Pedestrian", 2: "Car", 3: "Cyclist"}
#: ``score`` options of the detection readers (module docstring); ``"logit"`` = ``"sigmoid"``.
SCORE_CHOICES = ("auto", "sigmoid", "logit", "probability", "raw")
#: KITTI's ``alpha`` of rows without an observation angle (kept as written).
ALPHA_UNKNOWN = -10.0

_OBJECT_FIELDS = (
    "frame",
    "track_id",
    "obj_type",
    "truncated",
    "occluded",
    "alpha",
    "bbox",
    "dimensions",
    "location",
    "rotation_y",
    "score",
)


@dataclass(frozen=True, slots=True, eq=False)
class KittiObjects:
    """N KITTI rows (labels, detections or tracking results) as arrays.

    frame (N,) int64 0-based frame index; track_id (N,) int64 (-1 for detections and DontCare);
    obj_type (N,) str KITTI type as written (``Car``, ``DontCare``, ...); truncated (N,) float;
    occluded (N,) int64; alpha (N,) rad observation angle; bbox (N, 4) px ``x1 y1 x2 y2``;
    dimensions (N, 3) m ``h w l``; location (N, 3) m bottom centre in the rectified camera
    frame; rotation_y (N,) rad about camera y; score (N,) (NaN where the file has none).
    """

    frame: np.ndarray
    track_id: np.ndarray
    obj_type: np.ndarray
    truncated: np.ndarray
    occluded: np.ndarray
    alpha: np.ndarray
    bbox: np.ndarray
    dimensions: np.ndarray
    location: np.ndarray
    rotation_y: np.ndarray
    score: np.ndarray

    def __post_init__(self) -> None:
        n = np.shape(self.frame)[0]
        for name in _OBJECT_FIELDS:
            shape = np.shape(getattr(self, name))
            expected = (
                (n, 4) if name == "bbox" else (n, 3) if name in ("dimensions", "location") else (n,)
            )
            if shape != expected:
                raise ValueError(f"KittiObjects.{name} has shape {shape}, expected {expected}")

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    @classmethod
    def empty(cls) -> KittiObjects:
        """No rows."""
        return cls(
            frame=np.zeros(0, dtype=np.int64),
            track_id=np.zeros(0, dtype=np.int64),
            obj_type=np.zeros(0, dtype="<U16"),
            truncated=np.zeros(0),
            occluded=np.zeros(0, dtype=np.int64),
            alpha=np.zeros(0),
            bbox=np.zeros((0, 4)),
            dimensions=np.zeros((0, 3)),
            location=np.zeros((0, 3)),
            rotation_y=np.zeros(0),
            score=np.zeros(0),
        )

    def take(self, index: np.ndarray | slice) -> KittiObjects:
        """Rows selected by an integer index array, boolean mask or slice."""
        return KittiObjects(*(getattr(self, f)[index] for f in _OBJECT_FIELDS))

    @staticmethod
    def concat(parts: list[KittiObjects]) -> KittiObjects:
        """Concatenate row-wise (an empty list gives no rows)."""
        if not parts:
            return KittiObjects.empty()
        return KittiObjects(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in _OBJECT_FIELDS)
        )


def read_seqmap(path: str | os.PathLike[str]) -> list[tuple[str, int]]:
    """Read a KITTI seqmap (``0001 empty 000000 000447`` per line) -> [(sequence, n_frames)].

    The fourth column is the number of frames (as TrackEval reads it).
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as error:
        raise InputError(f"{path}: cannot read seqmap ({error})") from None
    out: list[tuple[str, int]] = []
    for row, line in enumerate(lines, start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < 4:
            raise InputError(f"{path}: row {row}: expected 4 fields, got {len(fields)}")
        try:
            out.append((f"{int(fields[0]):04d}", int(fields[3])))
        except ValueError:
            raise InputError(
                f"{path}: row {row}: sequence and frame count must be integers"
            ) from None
    if not out:
        raise InputError(f"{path}: seqmap lists no sequence")
    return out


def _split_rows(path: Path, sep: str | None, n_cols: tuple[int, ...]) -> list[list[str]]:
    try:
        text = path.read_text()
    except OSError as error:
        raise InputError(f"{path}: cannot read ({error})") from None
    rows = []
    for row, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        fields = [f.strip() for f in line.split(sep)] if sep else line.split()
        if fields and fields[-1] == "":
            fields = fields[:-1]
        if len(fields) not in n_cols:
            expected = " or ".join(str(n) for n in n_cols)
            raise InputError(f"{path}: row {row}: expected {expected} fields, got {len(fields)}")
        rows.append(fields)
    return rows


def _to_float(path: Path, table: np.ndarray, cols: list[int] | slice, what: str) -> np.ndarray:
    try:
        out = table[:, cols].astype(np.float64)
    except ValueError:
        raise InputError(f"{path}: field {what}: non-numeric value") from None
    bad = ~np.isfinite(out)
    if bad.any():
        row = int(np.nonzero(bad.any(axis=tuple(range(1, out.ndim))))[0][0])
        raise InputError(f"{path}: data row {row + 1}: field {what} is not finite")
    return out


def _integer(path: Path, values: np.ndarray, what: str) -> np.ndarray:
    out = values.astype(np.int64)
    if np.any(out != values):
        row = int(np.nonzero(out != values)[0][0])
        raise InputError(f"{path}: data row {row + 1}: field {what} must be an integer")
    return out


def wrap_kitti_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles (rad) wrapped into (-pi, pi]; values already in it are returned unchanged."""
    angle = np.asarray(angle, dtype=np.float64)
    wrapped = np.pi - np.mod(np.pi - angle, 2.0 * np.pi)
    wrapped = np.where(wrapped <= -np.pi, wrapped + 2.0 * np.pi, wrapped)  # mod rounded to 2 pi
    return np.where((angle > -np.pi) & (angle <= np.pi), angle, wrapped)


def _wrap_angles(
    obj_type: np.ndarray, alpha: np.ndarray, rotation_y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(alpha, rotation_y) wrapped into (-pi, pi], placeholders kept (module docstring)."""
    keep = obj_type == "DontCare"
    alpha = np.where(keep | (alpha == ALPHA_UNKNOWN), alpha, wrap_kitti_angle(alpha))
    return alpha, np.where(keep, rotation_y, wrap_kitti_angle(rotation_y))


def _check_dimensions(path: Path, dimensions: np.ndarray, rows: np.ndarray | None = None) -> None:
    """InputError naming the first row (of ``rows``, default all) with a size that is not
    positive (KITTI writes -1 only for DontCare regions)."""
    bad = (dimensions <= 0).any(axis=1)
    if rows is not None:
        bad &= rows
    if bad.any():
        row = int(np.argmax(bad))
        raise InputError(
            f"{path}: data row {row + 1}: dimensions (h w l) must be positive, got "
            f"{' '.join(f'{v:g}' for v in dimensions[row])}"
        )


def _label_table(path: Path, n_cols: tuple[int, ...]) -> KittiObjects:
    rows = _split_rows(path, None, n_cols)
    if not rows:
        return KittiObjects.empty()
    width = len(rows[0])
    if any(len(r) != width for r in rows):
        raise InputError(f"{path}: rows have different numbers of fields")
    table = np.array(rows, dtype=object)
    numeric = _to_float(
        path, table, [0, 1, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16], "numbers"
    )
    frame = _integer(path, numeric[:, 0], "frame")
    if np.any(frame < 0):
        raise InputError(f"{path}: data row {int(np.argmin(frame)) + 1}: negative frame")
    score = (
        _to_float(path, table, [17], "score")[:, 0] if width == 18 else np.full(len(rows), np.nan)
    )
    obj_type = table[:, 2].astype(str)
    _check_dimensions(path, numeric[:, 9:12], obj_type != "DontCare")
    alpha, rotation_y = _wrap_angles(obj_type, numeric[:, 4], numeric[:, 15])
    return KittiObjects(
        frame=frame,
        track_id=_integer(path, numeric[:, 1], "track_id"),
        obj_type=obj_type,
        truncated=numeric[:, 2],
        occluded=numeric[:, 3].astype(np.int64),
        alpha=alpha,
        bbox=numeric[:, 5:9],
        dimensions=numeric[:, 9:12],
        location=numeric[:, 12:15],
        rotation_y=rotation_y,
        score=score,
    )


def read_labels(path: str | os.PathLike[str]) -> KittiObjects:
    """Read a ``label_02`` ground-truth file (17 space-separated fields per row)."""
    return _label_table(Path(path), (17,))


def read_results(path: str | os.PathLike[str]) -> KittiObjects:
    """Read a KITTI tracking result file (17 fields, or 18 with a trailing score)."""
    return _label_table(Path(path), (17, 18))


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


def format_results(objects: KittiObjects) -> str:
    """Result-file text: ``frame id type 0 0 alpha x1 y1 x2 y2 h w l x y z ry score`` rows
    (scores with 17 significant digits, i.e. exactly: the evaluation ranks tracks by
    their mean score, and sigmoid scores near 1 differ only in the last digits)."""
    lines = []
    score = np.where(np.isnan(objects.score), 1.0, objects.score)
    for i in range(len(objects)):
        x1, y1, x2, y2 = objects.bbox[i]
        h, w, l = objects.dimensions[i]
        x, y, z = objects.location[i]
        lines.append(
            f"{objects.frame[i]} {objects.track_id[i]} {objects.obj_type[i]} 0 0 "
            f"{objects.alpha[i]:.6f} {x1:.4f} {y1:.4f} {x2:.4f} {y2:.4f} "
            f"{h:.6f} {w:.6f} {l:.6f} {x:.6f} {y:.6f} {z:.6f} {objects.rotation_y[i]:.6f} "
            f"{score[i]:.17g}"
        )
    return "\n".join(lines) + ("\n" if lines else "")


def write_results(path: str | os.PathLike[str], objects: KittiObjects) -> Path:
    """Write a KITTI tracking result file atomically (rows sorted by frame, stable).

    Raises InputError when a (frame, track id) pair repeats within a type.
    """
    order = np.argsort(objects.frame, kind="stable")
    objects = objects.take(order)
    if len(objects):
        key = np.stack(
            [objects.frame, objects.track_id, np.unique(objects.obj_type, return_inverse=True)[1]],
            1,
        )
        if len(np.unique(key, axis=0)) != len(objects):
            raise InputError(f"{path}: a (frame, track id) pair repeats within a type")
    return atomic_write_text(path, format_results(objects))
