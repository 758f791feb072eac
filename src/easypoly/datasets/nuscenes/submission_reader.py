"""Reading tracking submissions: the fast path, and the reference path that names the errors."""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from itertools import chain, repeat
from operator import itemgetter
from pathlib import Path
from typing import NoReturn

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES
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
from easypoly.datasets.nuscenes.submission import _TRACKING_IDS, MAX_BOXES_PER_SAMPLE
from easypoly.datasets.nuscenes.tables import Split
from easypoly.errors import InputError, InputWarning
from easypoly.tracks import TrackBoxes

#: Class id of each tracking-class code (index into NUSCENES_TRACKING_CLASSES).
_CLASS_ID_OF_CODE = _TRACKING_IDS.astype(np.int64)


@dataclass(frozen=True, eq=False)
class Submission:
    """A tracking submission read back: ``by_sample`` (every split sample) holds int64 ids that
    index ``id_names`` (the file's tracking_id strings, in order of first appearance)."""

    by_sample: dict[str, TrackBoxes]
    id_names: list[str] = field(default_factory=list)
    meta: dict = field(default_factory=dict)


def _id_name(track_id: object, token: str, index: int, path: Path) -> str:
    if isinstance(track_id, str):
        return track_id
    if isinstance(track_id, int) and not isinstance(track_id, bool):
        return str(track_id)
    raise InputError(f"{path}: sample {token} record {index}: bad tracking_id {track_id!r}")


def read_submission(
    path: str | os.PathLike[str], split: Split, *, ignore_other_samples: bool = False
) -> Submission:
    """Read and validate a tracking submission against what the official evaluation needs.

    Errors (naming the sample token and record index): a split sample missing, a sample outside
    the split (unless ``ignore_other_samples``: then an :class:`~easypoly.errors.InputWarning`
    counts them, as the devkit ignores them on a custom split), a sample token repeated as a
    key (JSON readers keep the last copy only), more than 500 boxes, unknown class, bad field,
    duplicate tracking id in a sample.
    """
    path = Path(path)
    submission = read_fast(
        path,
        lambda scanned: _submission_from_scan(scanned, path, split, ignore_other_samples),
        "tracking_name",
        NUSCENES_TRACKING_CLASSES,
        with_ids=True,
    )
    if submission is not None:
        return submission
    raw = read_input(path)
    with gc_paused():  # until the parsed file is freed: collecting it is slow and useless
        data, key_count = parse_json_counting(raw, path, SAMPLE_TOKEN_KEY)
        del raw
        results, meta = check_top_level(data, path)
        del data
        check_no_lost_records(path, results, key_count)
        submission = _submission(results, meta, path, split, ignore_other_samples)
        del results
    return submission


def _warn_foreign(path: Path, split: Split, foreign: list[str]) -> None:
    warnings.warn(
        f"{path}: {len(foreign)} result samples are not in split {split.name!r} and are "
        f"ignored (first: {foreign[0]})",
        InputWarning,
        stacklevel=4,
    )


def _submission_from_scan(
    scanned: ScannedFile, path: Path, split: Split, ignore_other_samples: bool
) -> Submission | None:
    """The submission of a file read by the fast path, or None when the reference path must
    read it (to raise the error it finds: every check of :func:`_submission` and of
    :func:`~._json.check_no_lost_records` is made here, without the messages)."""
    if scanned.repeats_a_key:
        return None
    tokens = scanned.tokens
    index = split.sample_index
    foreign = [token for token in tokens if token not in index]
    if foreign and not ignore_other_samples:
        return None
    position = {token: k for k, token in enumerate(tokens)}
    order = [position.get(token, -1) for token in split.sample_tokens]
    if -1 in order:
        return None  # a split sample is missing
    counts = scanned.counts[order]
    if len(counts) and counts.max() > MAX_BOXES_PER_SAMPLE:
        return None
    file_offsets = sample_offsets(scanned.counts.tolist())
    rows = _ranges(file_offsets[:-1][order], counts)  # split order
    joined = scanned.joined()
    translation, size, rotation, velocity, score, code, id_span = (
        a[rows] if len(rows) != len(a) or not _is_identity(rows) else a
        for a in (getattr(joined, name) for name in joined.COLUMNS)
    )
    if bad_rows(translation, size, rotation, velocity, score).any():
        return None
    ids, names = _tracking_ids(scanned.raw, id_span)
    sample = np.repeat(np.arange(len(order)), counts)
    order_ids = np.lexsort((ids, sample))
    same = (sample[order_ids][1:] == sample[order_ids][:-1]) & (
        ids[order_ids][1:] == ids[order_ids][:-1]
    )
    if same.any():
        return None  # a tracking id twice in a sample
    if foreign:
        _warn_foreign(path, split, foreign)
    offsets = sample_offsets(counts.tolist())
    columns = Columns(translation, size, rotation, velocity, score, code, *(np.zeros(0),) * 3)
    boxes = boxes_by_sample(split.sample_tokens, offsets, columns, _CLASS_ID_OF_CODE[code])
    starts, ends = offsets[:-1].tolist(), offsets[1:].tolist()
    by_sample = {
        token: TrackBoxes(boxes[token], ids[a:e])
        for token, a, e in zip(split.sample_tokens, starts, ends, strict=True)
    }
    return Submission(by_sample=by_sample, id_names=names, meta=scanned.meta)


def _is_identity(rows: np.ndarray) -> bool:
    return bool((rows == np.arange(len(rows))).all())


def _ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The concatenation of ``arange(start, start + count)`` over the pairs."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    nonzero = counts > 0
    starts, counts = starts[nonzero], counts[nonzero]
    step = np.ones(total, dtype=np.int64)
    heads = np.concatenate([[0], np.cumsum(counts)[:-1]])
    step[0] = starts[0]
    step[heads[1:]] = starts[1:] - (starts[:-1] + counts[:-1] - 1)
    return np.cumsum(step)


def _tracking_ids(raw: bytes, id_span: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """(int64 id of each record, indexing the id names in order of first appearance) from the
    byte spans of the tracking ids (strings, or integers read as their decimal text, which the
    scanner keeps to JSON's form: the text is ``str()`` of the integer, as the reference
    reader names it)."""
    names = [raw[a:b].decode() for a, b in id_span[:, :2].tolist()]
    uniques = dict.fromkeys(names)  # in order of first appearance
    id_of = {name: i for i, name in enumerate(uniques)}
    ids = np.fromiter(map(id_of.__getitem__, names), dtype=np.int64, count=len(names))
    return ids, list(uniques)


def _submission(
    results: dict, meta: dict, path: Path, split: Split, ignore_other_samples: bool
) -> Submission:
    index = split.sample_index
    foreign = [token for token in results if token not in index]
    if foreign and not ignore_other_samples:
        raise InputError(f"{path}: sample {foreign[0]} is not in split {split.name!r}")
    if foreign:
        _warn_foreign(path, split, foreign)
    tokens = split.sample_tokens
    groups = [results.get(token) for token in tokens]
    if any(g is None or len(g) > MAX_BOXES_PER_SAMPLE for g in groups):
        _raise_first_error(results, path, split)
    counts = list(map(len, groups))
    records = list(chain.from_iterable(groups))
    expected = list(chain.from_iterable(map(repeat, tokens, counts)))
    columns = extract_columns(records, expected, "tracking_name", NUSCENES_TRACKING_CLASSES)
    names = _id_names(records)
    if columns is None or names is None:
        _raise_first_error(results, path, split)
    uniques = dict.fromkeys(names)  # in order of first appearance
    id_of = {name: i for i, name in enumerate(uniques)}
    ids = np.fromiter(map(id_of.__getitem__, names), dtype=np.int64, count=len(names))
    sample = np.repeat(np.arange(len(tokens)), counts)
    bad = columns.bad.copy()
    order = np.lexsort((ids, sample))
    same = (sample[order][1:] == sample[order][:-1]) & (ids[order][1:] == ids[order][:-1])
    bad[order[1:][same]] = True
    if bad.any():
        first = int(sample[np.argmax(bad)])
        _check_sample(groups[first], tokens[first], path)
        _raise_first_error(results, path, split)  # not reached: the checks agree
    offsets = sample_offsets(counts)
    boxes = boxes_by_sample(tokens, offsets, columns, _CLASS_ID_OF_CODE[columns.code])
    starts, ends = offsets[:-1].tolist(), offsets[1:].tolist()
    by_sample = {
        token: TrackBoxes(boxes[token], ids[a:e])
        for token, a, e in zip(tokens, starts, ends, strict=True)
    }
    return Submission(by_sample=by_sample, id_names=list(uniques), meta=meta)


def _id_names(records: list) -> list[str] | None:
    """The tracking_id of each record as a string (integers converted), or None if one is
    missing or neither a string nor an integer."""
    try:
        raw = list(map(itemgetter("tracking_id"), records))
    except KeyError:
        return None
    types = set(map(type, raw))
    if types <= {str}:
        return raw
    if types <= {str, int}:
        return [t if type(t) is str else str(t) for t in raw]
    return None


def _check_sample(records: list, token: str, path: Path) -> None:
    """Validate one sample's records one by one, raising for the first problem."""
    if len(records) > MAX_BOXES_PER_SAMPLE:
        raise InputError(
            f"{path}: sample {token} has {len(records)} boxes (at most {MAX_BOXES_PER_SAMPLE})"
        )
    check_records(records, token, path, "tracking_name", NUSCENES_TRACKING_CLASSES)
    seen: set[str] = set()
    for i, record in enumerate(records):
        name = _id_name(record.get("tracking_id"), token, i, path)
        if name in seen:
            raise InputError(
                f"{path}: sample {token} record {i}: tracking_id {name!r} appears twice "
                "in the sample"
            )
        seen.add(name)


def _raise_first_error(results: dict, path: Path, split: Split) -> NoReturn:
    """Find and raise the first error of a submission, sample by sample in split order."""
    for token in split.sample_tokens:
        if token not in results:
            raise InputError(
                f"{path}: sample {token} of split {split.name!r} is missing "
                "(the evaluation needs every sample, with an empty list when there is no box)"
            )
        _check_sample(results[token], token, path)
    raise InputError(f"{path}: invalid box records")
