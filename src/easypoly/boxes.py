"""``Boxes``: the structure-of-arrays type that every stage passes around.

Conventions (global frame unless a dataset module says otherwise):

* ``center`` (N, 3): box centre x, y, z in metres (z is the *geometric* centre, as in nuScenes).
* ``size`` (N, 3): width, length, height in metres (nuScenes ``wlh`` order; length is along yaw).
* ``yaw`` (N,): heading in radians, counter-clockwise about +z from +x, wrapped to [-pi, pi).
* ``velocity`` (N, 2): vx, vy in m/s in the global frame.
* ``score`` (N,): detection or track confidence.
* ``label`` (N,): class id, an index into :func:`easypoly.classes.class_names`.

:meth:`Boxes.from_arrays` (and :meth:`Boxes.from_nuscenes`) validate like the file readers:
numbers (not strings or booleans), finite values, positive sizes, known class ids; errors are
:class:`~easypoly.errors.InputError` naming the field and row. The dataclass constructor, which
every stage calls on its hot path, checks shapes and dtypes only; :meth:`Boxes.validate` checks
the values of boxes built that way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.classes import CLASS_ID, class_names
from easypoly.errors import InputError

_FIELDS = ("center", "size", "yaw", "velocity", "score", "label")


class Box7:
    """Columns of the (N, 7) box layout ``x, y, z, w, l, h, yaw`` (:meth:`Boxes.box7`) that
    geometry, NMS and the filters work on, for numpy indexing (``box7[:, Box7.SIZE]``)."""

    X, Y, Z, W, L, H, YAW = range(7)
    XY = slice(0, 2)
    CENTER = slice(0, 3)
    SIZE = slice(3, 6)
    Z_SIZE = slice(2, 6)  # z, w, l, h
    NO_YAW = slice(0, 6)  # centre and size
    ALL = slice(0, 7)  # the seven columns of a wider array


_NUMBER_KINDS = frozenset("iuf")  # numpy dtype kinds read as numbers (not b, U, S, O, ...)
_INT_KINDS, _FLOAT_KINDS = frozenset("iu"), frozenset("f")
#: (field, shape after N, accepted dtype kinds)
_LAYOUT = (
    ("center", (3,), _FLOAT_KINDS),
    ("size", (3,), _FLOAT_KINDS),
    ("yaw", (), _FLOAT_KINDS),
    ("velocity", (2,), _FLOAT_KINDS),
    ("score", (), _FLOAT_KINDS),
    ("label", (), _INT_KINDS),
)


def _numbers(name: str, value: object, shape: tuple[int, ...] | None) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` (None: flattened); InputError if it holds
    something other than numbers or does not fit."""
    array = np.asarray(value)
    if array.dtype.kind not in _NUMBER_KINDS:
        raise InputError(f"Boxes.{name}: expected numbers, got {array.dtype} values")
    if shape is None:
        return array.astype(np.float64).reshape(-1)
    if array.size != int(np.prod(shape)):
        raise InputError(
            f"Boxes.{name}: expected {' x '.join(map(str, shape))} values (N = len(yaw)), got "
            f"shape {array.shape}"
        )
    return array.astype(np.float64).reshape(shape)


def _labels(value: object, n: int) -> np.ndarray:
    """Class ids as int64 (integral floats allowed); the range is checked by validate()."""
    raw = np.asarray(value)
    if raw.dtype.kind not in _INT_KINDS:
        array = _numbers("label", raw, (n,))  # floats (or an error for non-numbers)
        whole = np.isfinite(array) & (array == np.round(array))
        if not whole.all():
            row = int(np.argmax(~whole))
            raise InputError(f"Boxes.label row {row}: {array[row]!r} is not an integer class id")
        return array.astype(np.int64)
    if raw.size != n:
        raise InputError(f"Boxes.label: expected {n} values (N = len(yaw)), got shape {raw.shape}")
    return raw.astype(np.int64).reshape(n)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles (radians) to [-pi, pi)."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def yaw_from_quaternion(q: np.ndarray) -> np.ndarray:
    """Yaw (rad) of rotations given as (N, 4) quaternions ``w, x, y, z`` (need not be unit)."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    w, x, y, z = q.T
    # Homogeneous form: exact for unit quaternions and unchanged by scaling q.
    return np.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def quaternion_from_yaw(yaw: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions ``w, x, y, z`` of rotations by ``yaw`` (rad) about +z."""
    half = 0.5 * np.asarray(yaw, dtype=np.float64).reshape(-1)
    out = np.zeros((half.size, 4))
    out[:, 0] = np.cos(half)
    out[:, 3] = np.sin(half)
    return out


@dataclass(frozen=True, slots=True, eq=False)
class Boxes:
    """N oriented 3D boxes with velocity, score and class id (see module docstring for units)."""

    center: np.ndarray
    size: np.ndarray
    yaw: np.ndarray
    velocity: np.ndarray
    score: np.ndarray
    label: np.ndarray

    def __post_init__(self) -> None:
        # shapes and dtypes only: every stage builds Boxes on its hot path (values: validate())
        yaw = self.yaw
        n = yaw.shape[0] if getattr(yaw, "ndim", 0) else 0
        for name, tail, kinds in _LAYOUT:
            value = getattr(self, name)
            try:
                shape, kind = value.shape, value.dtype.kind
            except AttributeError:
                shape, kind = np.shape(value), None
            if shape != (n, *tail):
                raise ValueError(f"Boxes.{name} has shape {shape}, expected {(n, *tail)}")
            if kind not in kinds:
                expected = "an integer array" if name == "label" else "a float array"
                raise InputError(
                    f"Boxes.{name} must be {expected}, got "
                    f"{getattr(value, 'dtype', type(value).__name__)} (Boxes.from_arrays converts)"
                )

    @classmethod
    def empty(cls) -> Boxes:
        """A Boxes with no rows."""
        return cls(
            center=np.zeros((0, 3)),
            size=np.zeros((0, 3)),
            yaw=np.zeros(0),
            velocity=np.zeros((0, 2)),
            score=np.zeros(0),
            label=np.zeros(0, dtype=np.int64),
        )

    @classmethod
    def from_arrays(
        cls,
        center: np.ndarray,
        size: np.ndarray,
        yaw: np.ndarray,
        velocity: np.ndarray | None = None,
        score: np.ndarray | None = None,
        label: np.ndarray | None = None,
    ) -> Boxes:
        """Build from array-likes of numbers, validated (module docstring); missing velocity is
        0, score 1, label 0. ``yaw`` decides the number of boxes N; ``label`` may be integers
        or integral floats.

        Raises:
            InputError: naming the field (and row): a non-numeric value (string, boolean), a
                shape that does not fit N, a NaN or inf, a size that is not positive, a label
                that is not a class id.
        """
        yaw = _numbers("yaw", yaw, None)
        n = yaw.size
        boxes = cls(
            center=_numbers("center", center, (n, 3)),
            size=_numbers("size", size, (n, 3)),
            yaw=wrap_angle(yaw),
            velocity=np.zeros((n, 2))
            if velocity is None
            else _numbers("velocity", velocity, (n, 2)),
            score=np.ones(n) if score is None else _numbers("score", score, (n,)),
            label=np.zeros(n, dtype=np.int64) if label is None else _labels(label, n),
        )
        boxes.validate()
        return boxes

    @classmethod
    def from_nuscenes(
        cls,
        translation: np.ndarray,
        size: np.ndarray,
        rotation: np.ndarray,
        velocity: np.ndarray | None = None,
        score: np.ndarray | None = None,
        label: np.ndarray | None = None,
    ) -> Boxes:
        """Build from nuScenes fields: translation (N,3), size wlh (N,3), rotation wxyz (N,4)
        (validated as in :meth:`from_arrays`; a quaternion must have a norm of 1e-6 or more)."""
        q = _numbers("rotation", rotation, None).reshape(-1, 4)
        norm = np.sqrt(np.einsum("ij,ij->i", q, q))
        bad = ~(norm >= 1e-6)  # NaN too
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(f"Boxes.rotation row {row}: {q[row].tolist()} is no rotation")
        return cls.from_arrays(translation, size, yaw_from_quaternion(q), velocity, score, label)

    def validate(self) -> Boxes:
        """``self`` when every value is valid (finite, positive sizes, known class ids), else
        InputError naming the field and the first bad row."""
        for name in ("center", "size", "yaw", "velocity", "score"):
            value = getattr(self, name)
            finite = np.isfinite(value)
            if not finite.all():
                row = int(np.argmax(~finite if value.ndim == 1 else ~finite.all(1)))
                raise InputError(f"Boxes.{name} row {row}: {value[row].tolist()} is not finite")
        bad = (self.size <= 0).any(1)
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(
                f"Boxes.size row {row}: {self.size[row].tolist()} must be positive (w, l, h)"
            )
        n_classes = len(CLASS_ID)
        bad = (self.label < 0) | (self.label >= n_classes)
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(
                f"Boxes.label row {row}: {int(self.label[row])} is not a class id (0 to "
                f"{n_classes - 1}, easypoly.classes.class_names())"
            )
        return self

    def rotation_quaternion(self) -> np.ndarray:
        """(N, 4) unit quaternions ``w, x, y, z`` of the yaw rotations (nuScenes ``rotation``)."""
        return quaternion_from_yaw(self.yaw)

    def __len__(self) -> int:
        return int(self.yaw.shape[0])

    def take(self, index: np.ndarray | slice) -> Boxes:
        """Rows selected by an integer index array, boolean mask or slice."""
        return Boxes(*(getattr(self, f)[index] for f in _FIELDS))

    def replace(self, **fields: np.ndarray) -> Boxes:
        """A copy with some fields replaced."""
        return Boxes(**{f: fields.get(f, getattr(self, f)) for f in _FIELDS})

    @staticmethod
    def concat(parts: list[Boxes]) -> Boxes:
        """Concatenate several Boxes row-wise (an empty list gives an empty Boxes)."""
        if not parts:
            return Boxes.empty()
        return Boxes(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))

    def box7(self) -> np.ndarray:
        """(N, 7) array ``x, y, z, w, l, h, yaw``: the layout geometry and filters work on."""
        return np.concatenate([self.center, self.size, self.yaw[:, None]], axis=1)

    def class_names(self) -> list[str]:
        """Class name of each row."""
        names = class_names()
        return [names[i] for i in self.label]

    def corners_bev(self) -> np.ndarray:
        """(N, 4, 2) BEV corners, counter-clockwise, starting front-left."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        half_l = 0.5 * self.size[:, 1]
        half_w = 0.5 * self.size[:, 0]
        local = np.stack(
            [
                np.stack([half_l, half_w], -1),
                np.stack([-half_l, half_w], -1),
                np.stack([-half_l, -half_w], -1),
                np.stack([half_l, -half_w], -1),
            ],
            axis=1,
        )
        rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], axis=1)  # (N, 2, 2)
        return np.einsum("nij,nkj->nki", rot, local) + self.center[:, None, :2]
