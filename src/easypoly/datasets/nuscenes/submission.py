"""nuScenes tracking submissions: writing (what the official evaluation accepts), reading, and
perfect submissions built from the ground truth (for tests)."""

from __future__ import annotations

import os
import warnings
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
    check_no_lost_records,
    gc_paused,
    load_json_counting,
)
from easypoly.datasets.nuscenes.annotations import load_ground_truth
from easypoly.datasets.nuscenes.detections import (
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


def _submission_json(
    meta: dict, tokens: list[str], offsets: np.ndarray, tracks: TrackBoxes
) -> bytes:
    """A submission as JSON bytes: ``meta`` and, for each sample token (all of them, in order),
    its rows ``offsets[s]:offsets[s + 1]`` of ``tracks`` as records. orjson formats the numbers
    column by column; records are assembled from the row texts and joined once."""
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
    with gc_paused():
        data = _submission_json(meta, tokens, offsets, all_tracks)
    # the submission and its config become visible together (io_utils.OutputSet): an
    # interrupted run never leaves new tracks beside the previous run's config
    with OutputSet() as outputs:
        outputs.write_bytes(path, data)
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
    with gc_paused():  # until the parsed file is freed: collecting it is slow and useless
        data, key_count = load_json_counting(path, SAMPLE_TOKEN_KEY)
        results, meta = check_top_level(data, path)
        del data
        check_no_lost_records(path, results, key_count)
        submission = _submission(results, meta, path, split, ignore_other_samples)
        del results
    return submission


def _submission(
    results: dict, meta: dict, path: Path, split: Split, ignore_other_samples: bool
) -> Submission:
    index = split.sample_index
    foreign = [token for token in results if token not in index]
    if foreign and not ignore_other_samples:
        raise InputError(f"{path}: sample {foreign[0]} is not in split {split.name!r}")
    if foreign:
        warnings.warn(
            f"{path}: {len(foreign)} result samples are not in split {split.name!r} and are "
            f"ignored (first: {foreign[0]})",
            InputWarning,
            stacklevel=3,
        )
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
