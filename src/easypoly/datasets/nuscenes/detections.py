"""Reading a nuScenes detection-submission JSON into per-sample :class:`~easypoly.boxes.Boxes`.

Format (as published by CenterPoint and others)::

    {"meta": {...}, "results": {sample_token: [{"sample_token", "translation" [3], "size" [3] wlh,
     "rotation" [4] wxyz, "velocity" [2], "detection_name", "detection_score", ...}, ...]}}
"""

from __future__ import annotations

import logging
import math
import os
import warnings
from dataclasses import dataclass, field
from itertools import chain, repeat
from operator import itemgetter
from pathlib import Path
from typing import NoReturn

import numpy as np

from easypoly.boxes import Boxes, wrap_angle, yaw_from_quaternion
from easypoly.classes import CLASS_ID, NUSCENES_TRACKING_CLASSES
from easypoly.datasets.nuscenes._json import (
    SAMPLE_TOKEN_KEY,
    ScannedFile,
    check_no_lost_records,
    gc_paused,
    map_input,
    parse_json_counting,
    read_input,
    scan_file,
)
from easypoly.datasets.nuscenes.tables import Split
from easypoly.errors import InputError, InputWarning

#: The ten nuScenes detection classes; those that are not tracking classes are dropped on read.
DETECTION_CLASSES: tuple[str, ...] = (
    "car",
    "truck",
    "bus",
    "trailer",
    "construction_vehicle",
    "pedestrian",
    "motorcycle",
    "bicycle",
    "traffic_cone",
    "barrier",
)

_VECTOR_FIELDS = {"translation": 3, "size": 3, "rotation": 4, "velocity": 2}
_MIN_QUATERNION_NORM = 1e-6
_NUMBER_TYPES = frozenset({float, int})
_CHUNK = 2048
#: Per detection-class code: whether it is a tracking class, and its class id (-1: none).
_IS_TRACKING = np.array([n in NUSCENES_TRACKING_CLASSES for n in DETECTION_CLASSES])
_CLASS_ID_OF_CODE = np.array([CLASS_ID.get(n, -1) for n in DETECTION_CLASSES], dtype=np.int64)

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Detections:
    """Detections of every sample of a split.

    ``by_sample``: sample token -> Boxes (tracking classes only; an empty Boxes for samples absent
    from the file); ``dropped``: non-tracking class name -> number of boxes dropped;
    ``meta``: the file's ``meta`` object; ``missing``: the split's sample tokens absent from the
    file (in split order; read as frames without detections, with an :class:`InputWarning`).
    """

    by_sample: dict[str, Boxes]
    dropped: dict[str, int] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    missing: tuple[str, ...] = ()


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


def read_detections(
    path: str | os.PathLike[str],
    split: Split,
    *,
    ignore_other_samples: bool = False,
    logit_scores: bool = False,
) -> Detections:
    """Read and validate a detection submission for the samples of ``split``.

    Every record is validated (fields present, finite numbers, positive sizes, normalisable
    quaternion, known class, sample token in the split, a score in [0, 1] unless
    ``logit_scores``, for a config whose ``preprocess.score_transform`` maps logits); errors
    name the sample token and record index. A sample token repeated as a key is an error (JSON
    readers would keep its last copy only). Boxes of non-tracking classes are dropped and
    counted. Samples of other splits raise, unless ``ignore_other_samples`` (e.g. a full-val
    file read for a smaller split). Split samples absent from the file are read as frames
    without detections, with an :class:`~easypoly.errors.InputWarning` that counts them.
    """
    path = Path(path)
    scanned = scan_file(
        map_input(path), "detection_name", DETECTION_CLASSES, desc=f"reading {path.name}"
    )
    detections = None
    if isinstance(scanned, ScannedFile):
        detections = _detections_from_scan(scanned, split, ignore_other_samples, logit_scores)
        if detections is None:
            log.debug("%s: the fast reader found a problem; the reference reader names it", path)
    else:
        log.debug("%s: read by the reference reader (%s)", path, scanned)
    del scanned
    if detections is None:
        raw = read_input(path)
        detections = _read_reference(raw, path, split, ignore_other_samples, logit_scores)
        del raw
    if detections.missing:
        n, total = len(detections.missing), len(split.sample_tokens)
        warnings.warn(
            f"{path}: {n} of the {total} samples of split {split.name!r} have no entry "
            f"(first: {detections.missing[0]}); they are tracked as frames without detections",
            InputWarning,
            stacklevel=2,
        )
    return detections


def _read_reference(
    raw: bytes, path: Path, split: Split, ignore_other_samples: bool, logit_scores: bool
) -> Detections:
    """The reference reader: orjson's objects, validated column by column, and record by
    record where a check fails (for the message)."""
    with gc_paused():  # until the parsed file is freed: collecting it is slow and useless
        data, key_count = parse_json_counting(raw, path, SAMPLE_TOKEN_KEY)
        results, meta = check_top_level(data, path)
        del data
        detections = _detections(results, meta, path, split, ignore_other_samples, logit_scores)
        check_no_lost_records(path, results, key_count)
        del results
    return detections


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


def _detections_from_scan(
    scanned: ScannedFile, split: Split, ignore_other_samples: bool, logit_scores: bool
) -> Detections | None:
    """The detections of a file read by the fast path, or None when the reference path must
    read it (to raise the error it finds: every check of :func:`_detections` and of
    :func:`~._json.check_no_lost_records` is made here, without the messages)."""
    if scanned.repeats_a_key:
        return None
    tokens = scanned.tokens
    index = split.sample_index
    inside = np.fromiter((t in index for t in tokens), bool, len(tokens))
    if not inside.all() and not ignore_other_samples:
        return None
    boxes: dict[str, Boxes] = {}
    dropped = np.zeros(len(DETECTION_CLASSES), dtype=np.int64)
    first = 0
    for part in scanned.parts:  # each part's boxes are views of its arrays: no copies
        last = first + part.samples
        part_boxes = _part_boxes(part, tokens[first:last], scanned.counts[first:last],
                                 inside[first:last], logit_scores, dropped)  # fmt: skip
        if part_boxes is None:
            return None
        boxes.update(part_boxes)
        first = last
    present = set(tokens)
    return Detections(
        by_sample={token: boxes.get(token) or Boxes.empty() for token in split.sample_tokens},
        dropped=dict(
            sorted((DETECTION_CLASSES[c], n) for c, n in enumerate(dropped.tolist()) if n)
        ),
        meta=scanned.meta,
        missing=tuple(token for token in split.sample_tokens if token not in present),
    )


def _part_boxes(
    part, tokens: list[str], counts: np.ndarray, inside: np.ndarray, logit_scores: bool,
    dropped: np.ndarray,
) -> dict[str, Boxes] | None:  # fmt: skip
    """Boxes of the split samples among one scanned part's (None if a check fails); adds the
    records of non-tracking classes to ``dropped``."""
    columns = [part.translation, part.size, part.rotation, part.velocity, part.score, part.code]
    if not inside.all():
        columns = [c[np.repeat(inside, counts)] for c in columns]
        tokens = [t for t, k in zip(tokens, inside.tolist(), strict=True) if k]
        counts = counts[inside]
    translation, size, rotation, velocity, score, code = columns
    if bad_rows(translation, size, rotation, velocity, score).any():
        return None
    kept = _IS_TRACKING[code]
    if not logit_scores and ((score[kept] < 0.0) | (score[kept] > 1.0)).any():
        return None
    dropped += np.bincount(code[~kept], minlength=len(DETECTION_CLASSES))
    if not kept.all():
        translation, size, rotation, velocity, score, code = (
            c[kept] for c in (translation, size, rotation, velocity, score, code)
        )
    offsets = sample_offsets(counts.tolist())
    kept_offsets = np.concatenate([[0], np.cumsum(kept)])[offsets]
    columns = Columns(translation, size, rotation, velocity, score, code, kept, kept, kept)
    return boxes_by_sample(tokens, kept_offsets, columns, _CLASS_ID_OF_CODE[code])


def _detections(
    results: dict,
    meta: dict,
    path: Path,
    split: Split,
    ignore_other_samples: bool,
    logit_scores: bool,
) -> Detections:
    index = split.sample_index
    tokens = [token for token in results if token in index]
    if len(tokens) != len(results) and not ignore_other_samples:
        raise_first_error(results, path, split)
    groups = [results[token] for token in tokens]
    counts = list(map(len, groups))
    records = list(chain.from_iterable(groups))
    expected = list(chain.from_iterable(map(repeat, tokens, counts)))
    columns = extract_columns(
        records, expected, "detection_name", DETECTION_CLASSES, keep=_IS_TRACKING
    )
    offsets = sample_offsets(counts)
    if columns is not None and columns.bad.any():
        first = int(np.searchsorted(offsets, np.argmax(columns.bad), side="right")) - 1
        check_records(groups[first], tokens[first], path, "detection_name", DETECTION_CLASSES)
    if columns is None or columns.bad.any():
        raise_first_error(results, path, split, ignore_other_samples)
    if not logit_scores:
        _check_probabilities(columns, offsets, tokens, path)

    kept_offsets = np.concatenate([[0], np.cumsum(columns.kept)])[offsets]
    boxes = boxes_by_sample(tokens, kept_offsets, columns, _CLASS_ID_OF_CODE[columns.code])
    dropped = columns.dropped.tolist()
    return Detections(
        by_sample={token: boxes.get(token) or Boxes.empty() for token in split.sample_tokens},
        dropped=dict(sorted((DETECTION_CLASSES[c], n) for c, n in enumerate(dropped) if n)),
        meta=meta,
        missing=tuple(token for token in split.sample_tokens if token not in results),
    )


def _check_probabilities(columns: Columns, offsets: np.ndarray, tokens: list, path: Path) -> None:
    """InputError naming the first kept record whose score lies outside [0, 1]."""
    score = columns.score
    outside = (score < 0.0) | (score > 1.0)
    if not outside.any():
        return
    row = int(np.flatnonzero(columns.kept)[np.argmax(outside)])  # index among all records
    sample = int(np.searchsorted(offsets, row, side="right")) - 1
    raise InputError(
        f"{path}: sample {tokens[sample]} record {row - int(offsets[sample])}: detection_score "
        f"{score[np.argmax(outside)]!r} is outside [0, 1]; the tracker's score thresholds are "
        "probabilities (for logits, set preprocess.score_transform: sigmoid)"
    )


def raise_first_error(
    results: dict, path: Path, split: Split, ignore_other_samples: bool = False
) -> NoReturn:
    """Find and raise the first error of a detection file, record by record in file order."""
    index = split.sample_index
    for token, records in results.items():
        if token not in index:
            if ignore_other_samples:
                continue
            raise InputError(
                f"{path}: sample {token} is not in split {split.name!r} "
                f"({split.dataroot / split.version})"
            )
        check_records(records, token, path, "detection_name", DETECTION_CLASSES)
    raise InputError(f"{path}: invalid box records")  # the checks above agree with the columns
