"""A tracking submission's JSON text: numbers by orjson, records by a numba kernel or Python."""

from __future__ import annotations

from collections.abc import Iterator
from itertools import chain, repeat

import numpy as np
import orjson

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.tracks import TrackBoxes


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
# indexed by class id: a submission holds nuScenes tracking classes only (validated), whose ids
# are their positions in the vocabulary's built-in part
_NAME_JSON = [orjson.dumps(name) for name in NUSCENES_TRACKING_CLASSES]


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
