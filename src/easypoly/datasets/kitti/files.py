"""KITTI tracking text files: the row type, seqmaps, labels, tracking results (read and written).

Every reader (these and the detection readers, :mod:`easypoly.datasets.kitti.detection_files`)
returns :class:`KittiObjects`, one structure-of-arrays type for all three row kinds, in the
file's row order. Geometry stays in the rectified camera frame of the file (x right, y down,
z forward; ``location`` is the *bottom* centre; ``rotation_y`` about camera y);
:mod:`easypoly.datasets.kitti.frames` converts to the tracker's ground-plane frame.

Angles: every reader wraps ``rotation_y`` and ``alpha`` into (-pi, pi] (KITTI's range; values
already in it are kept bit for bit), except KITTI's placeholders: ``alpha`` -10 and the angles
of ``DontCare`` rows stay as written. (:func:`easypoly.boxes.wrap_angle`, used by the
frame conversion, gives [-pi, pi): the two differ only at -pi, the same heading.)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from easypoly.errors import InputError
from easypoly.io_utils import atomic_write_text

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
