"""nuScenes tracking submissions: writing (what the official evaluation accepts), reading, and
perfect submissions built from the ground truth (for tests)."""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from itertools import chain, repeat
from operator import itemgetter
from pathlib import Path
from typing import NoReturn

import numpy as np
import orjson
import yaml

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID, CLASS_NAMES, NUSCENES_TRACKING_CLASSES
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
from easypoly.datasets.nuscenes.annotations import load_ground_truth
from easypoly.datasets.nuscenes.detections import (
    Columns,
    bad_rows,
    boxes_by_sample,
    check_records,
    check_top_level,
    extract_columns,
    sample_offsets,
)
from easypoly.datasets.nuscenes.tables import Split, load_split
from easypoly.errors import InputError, InputWarning
from easypoly.io_utils import OutputSet
from easypoly.tracks import TrackBoxes

log = logging.getLogger(__name__)

#: The official evaluation rejects samples with more boxes than this.
MAX_BOXES_PER_SAMPLE = 500

#: ``meta`` written when none is given.
DEFAULT_META: dict[str, bool] = {
    "use_camera": False,
    "use_lidar": True,
    "use_radar": False,
    "use_map": False,
    "use_external": False,
}

_TRACKING_IDS = np.array([CLASS_ID[n] for n in NUSCENES_TRACKING_CLASSES])
#: Class id of each tracking-class code (index into NUSCENES_TRACKING_CLASSES).
_CLASS_ID_OF_CODE = _TRACKING_IDS.astype(np.int64)


def config_path_for(results_path: str | os.PathLike[str]) -> Path:
    """Where a results file's resolved config goes: ``tracks.json`` -> ``tracks.config.yaml``."""
    return Path(results_path).with_suffix(".config.yaml")


def _check_sample_tracks(token: str, tracks: TrackBoxes) -> None:
    """Raise for the first problem of one sample's tracks (NaN/inf, size, class, duplicate id)."""
    b = tracks.boxes
    finite = (
        np.isfinite(b.center).all(1)
        & np.isfinite(b.size).all(1)
        & np.isfinite(b.yaw)
        & np.isfinite(b.velocity).all(1)
        & np.isfinite(b.score)
    )
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise InputError(f"sample {token} track row {i} (id {tracks.ids[i]}): NaN or inf value")
    if (b.size <= 0).any():
        i = int(np.flatnonzero((b.size <= 0).any(1))[0])
        raise InputError(f"sample {token} track row {i} (id {tracks.ids[i]}): non-positive size")
    bad = ~np.isin(b.label, _TRACKING_IDS)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        label = int(b.label[i])
        name = CLASS_NAMES[label] if 0 <= label < len(CLASS_NAMES) else str(label)
        raise InputError(
            f"sample {token} track row {i} (id {tracks.ids[i]}): class {name!r} is not a "
            f"nuScenes tracking class ({', '.join(NUSCENES_TRACKING_CLASSES)})"
        )
    unique, counts = np.unique(tracks.ids, return_counts=True)
    if (counts > 1).any():
        raise InputError(
            f"sample {token}: tracking id {int(unique[counts > 1][0])} appears "
            f"{int(counts[counts > 1][0])} times (one box per id per frame)"
        )


def _first_bad_sample(sample: np.ndarray, ids: np.ndarray, boxes: Boxes) -> int | None:
    """Index of the first sample with a NaN/inf, non-positive size, non-tracking class or
    repeated id, or None; ``sample`` (N,) is each row's (non-decreasing) sample index."""
    bad = ~(
        np.isfinite(boxes.center).all(1)
        & np.isfinite(boxes.size).all(1)
        & np.isfinite(boxes.yaw)
        & np.isfinite(boxes.velocity).all(1)
        & np.isfinite(boxes.score)
    )
    bad |= (boxes.size <= 0).any(1) | ~np.isin(boxes.label, _TRACKING_IDS)
    order = np.lexsort((ids, sample))
    same = (sample[order][1:] == sample[order][:-1]) & (ids[order][1:] == ids[order][:-1])
    bad[order[1:][same]] = True
    return int(sample[np.argmax(bad)]) if bad.any() else None


def _top_scores(score: np.ndarray, offsets: np.ndarray, max_boxes: int) -> np.ndarray:
    """Boolean mask keeping, in each sample (rows ``offsets[s]:offsets[s + 1]``), the
    ``max_boxes`` highest scores (ties: the earlier row)."""
    keep = np.ones(score.shape[0], dtype=bool)
    counts = np.diff(offsets)
    for s in np.flatnonzero(counts > max_boxes).tolist():
        a, b = int(offsets[s]), int(offsets[s + 1])
        keep[a:b] = False
        keep[a + np.argsort(-score[a:b], kind="stable")[:max_boxes]] = True
    return keep


def _rows(array: np.ndarray) -> list[bytes]:
    """The JSON text of each row of an (N, K) array (``1.5,2.0``) or (N,) array (``1.5``)."""
    text = orjson.dumps(np.ascontiguousarray(array), option=orjson.OPT_SERIALIZE_NUMPY)
    if array.ndim == 2:
        return text[2:-2].split(b"],[")
    return text[1:-1].split(b",")


_RECORD = (
    b',{"sample_token":%s,"translation":[%s],"size":[%s],"rotation":[%s],"velocity":[%s],'
    b'"tracking_id":"%s","tracking_name":%s,"tracking_score":%s}'
)
_NAME_JSON = [orjson.dumps(name) for name in CLASS_NAMES]


#: the record text around its values, as the numba assembler takes it (see _RECORD)
_PIECES = (
    b'{"sample_token":', b',"translation":[', b'],"size":[', b'],"rotation":[',
    b'],"velocity":[', b'],"tracking_id":"', b'","tracking_name":', b',"tracking_score":', b"}",
)  # fmt: skip


def _table(items: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    offsets = np.cumsum([0] + [len(b) for b in items]).astype(np.int64)
    return np.frombuffer(b"".join(items), dtype=np.uint8), offsets


def _text(array: np.ndarray) -> np.ndarray:
    """orjson's JSON text of a numpy array, as uint8."""
    data = orjson.dumps(np.ascontiguousarray(array), option=orjson.OPT_SERIALIZE_NUMPY)
    return np.frombuffer(data, dtype=np.uint8)


def _submission_json(
    meta: dict, tokens: list[str], offsets: np.ndarray, tracks: TrackBoxes
) -> bytes | Iterator[np.ndarray]:
    """A submission as JSON bytes, or as an iterator of pieces (uint8 arrays) to write one
    after the other: ``meta`` and, for each sample token (all of them, in order), its rows
    ``offsets[s]:offsets[s + 1]`` of ``tracks`` as records. orjson formats the numbers column
    by column; with numba, a kernel copies the row texts into the records
    (``_assemble.assemble_submission``) a few thousand samples at a time, else the records are
    assembled from the row texts in Python and joined once. Both give the same bytes."""
    from easypoly import _numba

    if _numba.enabled():
        return _submission_pieces(meta, tokens, offsets, tracks)
    return _submission_json_python(meta, tokens, offsets, tracks)


#: records per piece of :func:`_submission_pieces` (about 8 MiB of JSON)
_PIECE_RECORDS = 1 << 15


def _submission_pieces(
    meta: dict, tokens: list[str], offsets: np.ndarray, tracks: TrackBoxes
) -> Iterator[np.ndarray]:
    """:func:`_submission_json` with numba: the head, then the samples of about
    :data:`_PIECE_RECORDS` records at a time, each assembled in one reused buffer (fresh memory is
    slow to touch: a 300 MB buffer costs about a second on the build machine), then the tail.
    Each piece is valid until the next one is asked for."""
    from easypoly.datasets.nuscenes._assemble import assemble_submission

    yield np.frombuffer(
        b'{"meta":' + orjson.dumps(meta, option=orjson.OPT_SERIALIZE_NUMPY) + b',"results":{',
        dtype=np.uint8,
    )
    keys, key_offsets = _table([orjson.dumps(token) for token in tokens])
    key_lengths = np.diff(key_offsets)
    pieces, piece_offsets = _table(list(_PIECES))
    names, name_offsets = _table(_NAME_JSON)
    counts = np.diff(offsets).astype(np.int64)
    b = tracks.boxes
    rotation = b.rotation_quaternion()
    label = np.ascontiguousarray(b.label, dtype=np.int64)
    per_record = len(pieces) + int(np.diff(name_offsets).max())
    cuts = np.searchsorted(offsets, np.arange(_PIECE_RECORDS, int(offsets[-1]), _PIECE_RECORDS))
    bounds = np.unique(np.concatenate([[0], cuts, [len(tokens)]]))
    buffer = np.empty(0, dtype=np.uint8)
    for first, last in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
        a, e = int(offsets[first]), int(offsets[last])
        texts = [
            _text(column[a:e])
            for column in (b.center, b.size, rotation, b.velocity, b.score, tracks.ids)
        ]
        size = 4 * (last - first) + int(key_lengths[first:last] @ (counts[first:last] + 1))
        size += (e - a) * per_record + sum(map(len, texts))
        if len(buffer) < size:
            buffer = np.empty(max(size, 2 * len(buffer)), dtype=np.uint8)
        n = assemble_submission(
            buffer, keys, key_offsets, counts, first, last, pieces, piece_offsets, *texts,
            names, name_offsets, label[a:e],
        )  # fmt: skip
        yield buffer[:n]
    yield np.frombuffer(b"}}", dtype=np.uint8)


def _submission_json_python(
    meta: dict, tokens: list[str], offsets: np.ndarray, tracks: TrackBoxes
) -> bytes:
    keys = [orjson.dumps(token) for token in tokens]
    records: list[bytes] = []
    if len(tracks):
        b = tracks.boxes
        records = list(
            map(
                _RECORD.__mod__,
                zip(
                    chain.from_iterable(map(repeat, keys, np.diff(offsets).tolist())),
                    _rows(b.center),
                    _rows(b.size),
                    _rows(b.rotation_quaternion()),
                    _rows(b.velocity),
                    _rows(tracks.ids),
                    map(_NAME_JSON.__getitem__, b.label.tolist()),
                    _rows(b.score),
                    strict=True,
                ),
            )
        )
    # Each record starts with a comma; the first of a sample gets the text before it instead
    # (the sample key, and any empty samples and the file head before that).
    pending = b'{"meta":' + orjson.dumps(meta, option=orjson.OPT_SERIALIZE_NUMPY) + b',"results":{'
    sep = b""
    for key, a, e in zip(keys, offsets[:-1].tolist(), offsets[1:].tolist(), strict=True):
        text = sep + key + b":["
        sep = b","
        if a == e:
            pending += text + b"]"
            continue
        records[a] = pending + text + records[a][1:]
        records[e - 1] += b"]"
        pending = b""
    records.append(pending + b"}}")
    return b"".join(records)


def _yaml_text(config: dict) -> str:
    """YAML of a config dict (tuples and numpy values become plain lists and numbers)."""
    return yaml.safe_dump(_plain(config), sort_keys=False)


def _plain(value: object) -> object:
    """Plain YAML-ready data; floats stay as they are (a JSON round trip would turn the
    thresholds' -inf into null, which does not reload)."""
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_submission(
    path: str | os.PathLike[str],
    split: Split,
    tracks: dict[str, TrackBoxes],
    meta: dict | None = None,
    config: dict | None = None,
    *,
    max_boxes: int = MAX_BOXES_PER_SAMPLE,
) -> Path:
    """Write a tracking submission for every sample of ``split`` (absent samples: empty lists).

    Checks before writing anything: sample tokens in the split, only the 7 tracking classes,
    one box per tracking id per sample, no NaN/inf, positive sizes; keeps the ``max_boxes``
    highest-scoring boxes of a sample. Writes atomically; ``config`` (the resolved config), when
    given, goes to :func:`config_path_for` beside it, the two renamed into place together
    (:class:`~easypoly.io_utils.OutputSet`). Returns the path written.
    """
    path = Path(path)
    index = split.sample_index
    foreign = [token for token in tracks if token not in index]
    if foreign:
        raise InputError(f"tracks for sample {foreign[0]}, which is not in split {split.name!r}")
    tokens = split.sample_tokens
    present = [tracks.get(token) for token in tokens]
    parts = [t for t in present if t is not None and len(t)]
    counts = [0 if t is None else len(t) for t in present]
    offsets = sample_offsets(counts)
    if parts:
        boxes = Boxes.concat([t.boxes for t in parts])
        ids = np.concatenate([t.ids for t in parts])
    else:
        boxes, ids = Boxes.empty(), np.zeros(0, dtype=np.int64)
    first = _first_bad_sample(np.repeat(np.arange(len(tokens)), counts), ids, boxes)
    if first is not None:
        _check_sample_tracks(tokens[first], present[first])
        raise InputError(f"sample {tokens[first]}: invalid tracks")  # not reached
    all_tracks = TrackBoxes(boxes, ids)
    keep = _top_scores(boxes.score, offsets, max_boxes)
    if not keep.all():
        _warn_capped(path, tokens, np.diff(offsets), max_boxes)
        all_tracks = all_tracks.take(keep)
        offsets = np.concatenate([[0], np.cumsum(keep)])[offsets]
    config_text = None if config is None else _yaml_text(config)
    meta = DEFAULT_META if meta is None else meta
    # the submission and its config become visible together (io_utils.OutputSet): an
    # interrupted run never leaves new tracks beside the previous run's config
    with gc_paused(), OutputSet() as outputs:
        data = _submission_json(meta, tokens, offsets, all_tracks)
        outputs.write_bytes(path, data, desc=f"writing {path.name}")
        if config_text is not None:
            outputs.write_text(config_path_for(path), config_text)
        outputs.commit()
    return path


def _warn_capped(path: Path, tokens: list[str], counts: np.ndarray, max_boxes: int) -> None:
    over = np.flatnonzero(counts > max_boxes)
    warnings.warn(
        f"{path}: {len(over)} samples have more than {max_boxes} tracked boxes (the "
        f"evaluation's limit; most: {int(counts.max())} in sample {tokens[int(np.argmax(counts))]}"
        f"); only the {max_boxes} highest-scoring of each are written, "
        f"{int((counts[over] - max_boxes).sum())} boxes left out",
        InputWarning,
        stacklevel=3,
    )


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
    scanned = scan_file(
        map_input(path), "tracking_name", NUSCENES_TRACKING_CLASSES, with_ids=True,
        desc=f"reading {path.name}",
    )  # fmt: skip
    submission = None
    if isinstance(scanned, ScannedFile):
        submission = _submission_from_scan(scanned, path, split, ignore_other_samples)
        if submission is None:
            log.debug("%s: the fast reader found a problem; the reference reader names it", path)
    else:
        log.debug("%s: read by the reference reader (%s)", path, scanned)
    del scanned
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


def submission_from_ground_truth(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str | Split,
    *,
    visible_only: bool = True,
) -> dict[str, TrackBoxes]:
    """Perfect tracks from ``sample_annotation``: one id per instance token (numbered in order of
    first appearance), the devkit's category -> tracking-class mapping, score 1, the devkit's
    centred-difference velocity (0 where it has none).

    ``visible_only`` drops annotations with no lidar or radar points, which the evaluation
    removes from the ground truth (a submission keeping them would score them as false positives).
    """
    if not isinstance(split, Split):
        split = load_split(dataroot, version, split)
    id_of: dict[str, int] = {}
    out: dict[str, TrackBoxes] = {}
    for token, frame in load_ground_truth(split).items():
        keep = frame.num_pts > 0 if visible_only else np.ones(len(frame.boxes), dtype=bool)
        boxes = frame.boxes.take(keep)
        boxes = boxes.replace(velocity=np.nan_to_num(boxes.velocity, nan=0.0))
        ids = [
            id_of.setdefault(inst, len(id_of))
            for inst, k in zip(frame.instance_tokens, keep, strict=True)
            if k
        ]
        out[token] = TrackBoxes(boxes, np.array(ids, dtype=np.int64))
    return out


def warm_up_io() -> float:
    """Compile (or load from numba's cache) the kernels of the JSON fast paths (the readers'
    scanner, the writer's assembler) on a tiny file; the seconds it took (0 without numba)."""
    import time

    from easypoly import _numba
    from easypoly.datasets.nuscenes._json import scan_file
    from easypoly.datasets.nuscenes.detections import DETECTION_CLASSES

    if not _numba.enabled():
        return 0.0
    start = time.perf_counter()
    record = (
        b'{"sample_token":"t","translation":[1.5,-2,3e0],"size":[1,1,0.12345678901234567],'
        b'"rotation":[1,0,0,0],"velocity":[0,0],"NAME":"car","SCORE":0.5,"ID":"1",'
        b'"attribute_name":"","x":[null,true,{"a":1.0}]}'
    )
    for name, names in (("detection", DETECTION_CLASSES), ("tracking", NUSCENES_TRACKING_CLASSES)):
        text = record.replace(b"NAME", f"{name}_name".encode()).replace(
            b"SCORE", f"{name}_score".encode()
        )
        text = text.replace(b"ID", b"tracking_id" if name == "tracking" else b"other")
        scan_file(b'{"meta":{},"results":{"t":[' + text + b"]}}", f"{name}_name", names,
                  with_ids=name == "tracking")  # fmt: skip
    tracks = TrackBoxes(
        Boxes.from_arrays(center=[[0.0, 0.0, 0.0]], size=[[1.0, 1.0, 1.0]], yaw=[0.0],
                          velocity=[[0.0, 0.0]], score=[0.5], label=[CLASS_ID["car"]]),
        np.zeros(1, dtype=np.int64),
    )  # fmt: skip
    b"".join(_submission_json(DEFAULT_META, ["t"], np.array([0, 1]), tracks))
    return time.perf_counter() - start
