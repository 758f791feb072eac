"""The box records of a submission's ``results``: checks and columns, for both readers."""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import chain, repeat
from operator import itemgetter
from pathlib import Path

import numpy as np

from easypoly.boxes import Boxes, wrap_angle, yaw_from_quaternion
from easypoly.errors import InputError

_VECTOR_FIELDS = {"translation": 3, "size": 3, "rotation": 4, "velocity": 2}
_MIN_QUATERNION_NORM = 1e-6
_NUMBER_TYPES = frozenset({float, int})
_CHUNK = 2048


def check_top_level(data: object, path: Path) -> tuple[dict, dict]:
    """Return (results, meta) of a submission, checking the top-level structure."""
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object with 'results' and 'meta'")
    for key in ("results", "meta"):
        if key not in data:
            raise InputError(f"{path}: missing top-level field {key!r}")
        if not isinstance(data[key], dict):
            raise InputError(f"{path}: top-level {key!r} must be an object")
    for token, records in data["results"].items():
        if not isinstance(records, list):
            raise InputError(f"{path}: results[{token!r}] must be a list of boxes")
    return data["results"], data["meta"]


def _is_number(value: object) -> bool:
    """A finite int or float (not a bool; not an integer beyond the float range)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def check_record(
    record: object, token: str, index: int, path: Path, name_field: str, names: tuple[str, ...]
) -> None:
    """Validate one box record; InputError naming the file, sample token and record index."""
    where = f"{path}: sample {token} record {index}"
    if not isinstance(record, dict):
        raise InputError(f"{where}: expected an object, got {type(record).__name__}")
    score_field = name_field.replace("_name", "_score")
    for key in ("sample_token", *_VECTOR_FIELDS, name_field, score_field):
        if key not in record:
            raise InputError(f"{where}: missing field {key!r}")
    if record["sample_token"] != token:
        raise InputError(f"{where}: sample_token {record['sample_token']!r} differs from its key")
    for key, length in _VECTOR_FIELDS.items():
        value = record[key]
        if not isinstance(value, list) or len(value) != length:
            raise InputError(f"{where}: {key!r} must be a list of {length} numbers, got {value!r}")
        if not all(_is_number(v) for v in value):
            raise InputError(f"{where}: {key!r} has a non-finite or non-numeric value: {value!r}")
    if not all(v > 0 for v in record["size"]):
        raise InputError(f"{where}: 'size' must be positive, got {record['size']!r}")
    if math.sqrt(sum(v * v for v in record["rotation"])) < _MIN_QUATERNION_NORM:
        raise InputError(f"{where}: 'rotation' quaternion {record['rotation']!r} has zero norm")
    if record[name_field] not in names:
        raise InputError(
            f"{where}: unknown {name_field} {record[name_field]!r}; known: {', '.join(names)}"
        )
    if not _is_number(record[score_field]):
        raise InputError(f"{where}: {score_field!r} must be a finite number")


@dataclass(frozen=True, eq=False)
class Columns:
    """The fields of N box records (several samples, in order) as arrays.

    Rows of the K kept records (all, or those of the classes to keep): ``translation`` (K, 3),
    ``size`` (K, 3), ``rotation`` (K, 4), ``velocity`` (K, 2), ``score`` (K,) float64,
    ``code`` (K,) int64 index of the class name in the known names. Of all N records:
    ``kept`` (N,) bool; ``bad`` (N,) bool, failing a value check (token, finiteness, size,
    quaternion norm, class name); ``dropped`` (number of names,) records not kept, per class.
    """

    translation: np.ndarray
    size: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    score: np.ndarray
    code: np.ndarray
    kept: np.ndarray
    bad: np.ndarray
    dropped: np.ndarray


def _number_column(column: list, width: int) -> np.ndarray | None:
    """(N, width) float64 array of a column of number lists (``width`` 0: (N,) of numbers), or
    None if an entry is not a list of ``width`` numbers (finiteness is checked by the caller)."""
    n = len(column)
    try:
        if width and n and set(map(len, column)) != {width}:
            return None
        flat = chain.from_iterable(column) if width else column
        if not set(map(type, flat)) <= _NUMBER_TYPES:  # no bool, str, None, list, ...
            return None
        flat = chain.from_iterable(column) if width else column
        values = np.fromiter(flat, dtype=np.float64, count=n * max(width, 1))
    except (TypeError, OverflowError):  # a number instead of a list; an integer beyond float
        return None
    return values.reshape(n, width) if width else values


def extract_columns(
    records: list,
    tokens: list[str],
    name_field: str,
    names: tuple[str, ...],
    keep: np.ndarray | None = None,
) -> Columns | None:
    """Columns of ``records`` (``tokens``: the sample token each must carry), validated with
    numpy, keeping the rows whose class code has ``keep`` (bool per name; default all). None
    when the structure is wrong somewhere (not an object, a missing field, a non-numeric or
    misshapen vector): the caller then finds the record.

    Works through the records in chunks of :data:`_CHUNK`: column passes over a few thousand
    records stay in the CPU cache, about twice as fast as passes over millions.
    """
    n = len(records)
    keep = np.ones(len(names) + 1, dtype=bool) if keep is None else np.append(keep, True)
    out = [np.empty((n, width)) for width in _VECTOR_FIELDS.values()] + [np.empty(n)]
    code = np.empty(n, dtype=np.int64)
    kept = np.empty(n, dtype=bool)
    bad = np.empty(n, dtype=bool)
    dropped = np.zeros(len(names), dtype=np.int64)
    row = 0
    for start in range(0, n, _CHUNK):
        end = min(start + _CHUNK, n)
        chunk = _chunk_columns(records[start:end], tokens[start:end], name_field, names)
        if chunk is None:
            return None
        *arrays, chunk_code, bad[start:end] = chunk
        mask = keep[chunk_code]  # code -1 (unknown, a bad row) is kept: keep[-1]
        kept[start:end] = mask
        dropped += np.bincount(chunk_code[~mask], minlength=len(names))
        stop = row + int(np.count_nonzero(mask))
        for target, array in zip(out, arrays, strict=True):
            target[row:stop] = array[mask]
        code[row:stop] = chunk_code[mask]
        row = stop
    return Columns(*(a[:row] for a in out), code[:row], kept, bad, dropped)


def _chunk_columns(
    records: list, tokens: list[str], name_field: str, names: tuple[str, ...]
) -> tuple[np.ndarray, ...] | None:
    """(translation, size, rotation, velocity, score, code, bad) of a chunk of records (see
    :class:`Columns`), or None if its structure is wrong."""
    score_field = name_field.replace("_name", "_score")
    try:
        token_column = list(map(itemgetter("sample_token"), records))
        vectors = [
            _number_column(list(map(itemgetter(key), records)), width)
            for key, width in _VECTOR_FIELDS.items()
        ]
        score = _number_column(list(map(itemgetter(score_field), records)), 0)
        code_of = {name: i for i, name in enumerate(names)}
        codes = list(map(code_of.get, map(itemgetter(name_field), records), repeat(-1)))
    except (KeyError, TypeError):  # not a dict / missing field / unhashable class name
        return None
    if score is None or any(v is None for v in vectors):
        return None
    translation, size, rotation, velocity = vectors
    code = np.array(codes, dtype=np.int64)
    if token_column == tokens:
        bad = np.zeros(len(records), dtype=bool)
    else:
        bad = np.array([a != b for a, b in zip(token_column, tokens, strict=True)], dtype=bool)
    bad |= bad_rows(translation, size, rotation, velocity, score)
    bad |= code < 0
    return translation, size, rotation, velocity, score, code, bad


def check_records(
    records: list, token: str, path: Path, name_field: str, names: tuple[str, ...]
) -> None:
    """Validate one sample's records one by one, raising for the first bad one."""
    for i, record in enumerate(records):
        check_record(record, token, i, path, name_field, names)


def sample_offsets(counts: list[int]) -> np.ndarray:
    """(S + 1,) start of each sample's rows in the concatenated records, then the total."""
    return np.concatenate([[0], np.cumsum(counts, dtype=np.int64)])


def boxes_by_sample(
    tokens: list[str], offsets: np.ndarray, columns: Columns, label: np.ndarray
) -> dict[str, Boxes]:
    """Per-sample Boxes (views of arrays built once for all records); ``label`` (N,) class ids."""
    center, size, velocity, score = (
        columns.translation,
        columns.size,
        columns.velocity,
        columns.score,
    )
    yaw = wrap_angle(yaw_from_quaternion(columns.rotation))
    starts, ends = offsets[:-1].tolist(), offsets[1:].tolist()
    return {
        token: Boxes(center[a:b], size[a:b], yaw[a:b], velocity[a:b], score[a:b], label[a:b])
        for token, a, b in zip(tokens, starts, ends, strict=True)
    }


def bad_rows(translation, size, rotation, velocity, score) -> np.ndarray:
    """Rows failing a value check: a non-finite number, a non-positive size, a quaternion of
    (near) zero norm."""
    bad = ~(
        np.isfinite(translation).all(1)
        & np.isfinite(size).all(1)
        & np.isfinite(rotation).all(1)
        & np.isfinite(velocity).all(1)
        & np.isfinite(score)
    )
    bad |= (size <= 0).any(1)
    bad |= np.sqrt(np.einsum("ij,ij->i", rotation, rotation)) < _MIN_QUATERNION_NORM
    return bad
