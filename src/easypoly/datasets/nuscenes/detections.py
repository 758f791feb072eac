"""Reading a nuScenes detection-submission JSON into per-sample :class:`~easypoly.boxes.Boxes`.

Format (as published by CenterPoint and others)::

    {"meta": {...}, "results": {sample_token: [{"sample_token", "translation" [3], "size" [3] wlh,
     "rotation" [4] wxyz, "velocity" [2], "detection_name", "detection_score", ...}, ...]}}
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from itertools import chain, repeat
from pathlib import Path
from typing import NoReturn

import numpy as np

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID, NUSCENES_TRACKING_CLASSES
from easypoly.datasets.nuscenes._json import (
    SAMPLE_TOKEN_KEY,
    check_no_lost_records,
    gc_paused,
    parse_json_counting,
    read_input,
)
from easypoly.datasets.nuscenes._scan_file import ScannedFile, read_fast
from easypoly.datasets.nuscenes.records import (
    Columns,
    bad_rows,
    boxes_by_sample,
    check_records,
    check_top_level,
    extract_columns,
    sample_offsets,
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

#: Per detection-class code: whether it is a tracking class, and its class id (-1: none).
_IS_TRACKING = np.array([n in NUSCENES_TRACKING_CLASSES for n in DETECTION_CLASSES])
_CLASS_ID_OF_CODE = np.array([CLASS_ID.get(n, -1) for n in DETECTION_CLASSES], dtype=np.int64)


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
    detections = read_fast(
        path,
        lambda scanned: _detections_from_scan(scanned, split, ignore_other_samples, logit_scores),
        "detection_name",
        DETECTION_CLASSES,
    )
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
