"""The fast path's reading of a whole submission file: its top-level object, into columns."""

from __future__ import annotations

import codecs
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
import orjson

from easypoly.datasets.nuscenes._json import map_input
from easypoly.datasets.nuscenes._scan_threads import _scan_results

log = logging.getLogger(__name__)
T = TypeVar("T")

#: keys of a box record, in the order of the scanner's key table (``_scan_records.scan_results``)
_RECORD_KEYS = ("sample_token", "translation", "size", "rotation", "velocity")


@dataclass(frozen=True, eq=False)
class ScannedPart:
    """The records of ``samples`` consecutive samples of a :class:`ScannedFile`, as columns
    (``code``: index of the class name; ``id_span`` (N, 3): start, end and kind (0 string,
    1 integer) of each tracking id in the file's bytes, or None)."""

    samples: int
    translation: np.ndarray
    size: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    score: np.ndarray
    code: np.ndarray
    id_span: np.ndarray | None

    COLUMNS = ("translation", "size", "rotation", "velocity", "score", "code", "id_span")


@dataclass(frozen=True, eq=False)
class ScannedFile:
    """A submission file read by the fast path (:func:`scan_file`): the samples of ``results``
    in file order (``tokens``, ``counts`` records each) and the columns of their records, in
    that order, in one or two ``parts`` (one per scanner thread; :meth:`joined`: in one).
    ``key_count``: how often the bytes ``"sample_token"`` occur in the file (as
    :data:`~._json.SAMPLE_TOKEN_KEY` counts them)."""

    raw: object
    meta: dict
    tokens: list[str]
    counts: np.ndarray
    parts: tuple[ScannedPart, ...]
    key_count: int

    @property
    def records(self) -> int:
        return sum(len(part.score) for part in self.parts)

    @property
    def repeats_a_key(self) -> bool:
        """Whether a sample token, or a ``"sample_token"`` key, occurs more than once (the
        reference path then reports which)."""
        return len(set(self.tokens)) != len(self.tokens) or self.key_count > self.records

    def joined(self) -> ScannedPart:
        """All the records in one part (the part itself when there is one)."""
        if len(self.parts) == 1:
            return self.parts[0]
        columns = []
        for name in ScannedPart.COLUMNS:
            pieces = [getattr(part, name) for part in self.parts]
            columns.append(None if pieces[0] is None else np.concatenate(pieces))
        return ScannedPart(len(self.tokens), *columns)


def _table(words: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    encoded = [w.encode() for w in words]
    offsets = np.cumsum([0] + [len(w) for w in encoded]).astype(np.int64)
    return np.frombuffer(b"".join(encoded), dtype=np.uint8).copy(), offsets


def scan_file(
    raw,
    name_field: str,
    names: tuple[str, ...],
    *,
    with_ids: bool = False,
    desc: str | None = None,
) -> ScannedFile | str:
    """Read a submission's bytes with the numba scanner (:mod:`._scan`) straight into arrays.

    Returns a :class:`ScannedFile`, or a string saying why the fast path does not apply
    (numba off, invalid or unusual JSON, a field missing, repeated or of another type, ...):
    the caller then reads the file with the reference path, which reports any error.
    ``raw``: the file's bytes (or a memory map, :func:`~._json.map_input`); ``desc``: the label of a
    progress bar over them (:mod:`easypoly.progress`; none without).
    """
    from easypoly import _numba
    from easypoly.datasets.nuscenes import _scan

    if not _numba.enabled():
        return "numba is off"
    buf = np.frombuffer(raw, dtype=np.uint8)
    n = len(buf)
    state = np.zeros(_scan.STATE_SIZE, dtype=np.int64)
    stack = np.zeros(512, dtype=np.uint8)
    score_field = name_field.replace("_name", "_score")
    keys = _RECORD_KEYS + (name_field, score_field, "tracking_id")
    key_table, key_offsets = _table(keys)
    name_table, name_offsets = _table(names)

    i = _scan.ws(buf, 0)
    if i >= n or buf[i] != ord("{"):
        return "the file is not a JSON object"
    i = _scan.ws(buf, i + 1)
    meta_span: tuple[int, int] | None = None
    columns: tuple | None = None
    while True:
        if i >= n or buf[i] != ord('"'):
            return f"no key at byte {i}"
        end, flags = _scan.string_end(buf, i)
        state[_scan.S_FLAGS] |= flags
        if end < 0 or flags & _scan.ESCAPED:
            return f"an escaped or invalid key at byte {i}"
        key = raw[i + 1 : end - 1]
        state[_scan.S_KEY_COUNT] += key == b"sample_token"
        i = _scan.ws(buf, end)
        if i >= n or buf[i] != ord(":"):
            return f"no ':' at byte {i}"
        i = _scan.ws(buf, i + 1)
        if key == b"results":
            if columns is not None or i >= n or buf[i] != ord("{"):
                return "'results' repeated or not an object"
            state[_scan.S_POS] = i + 1
            tables = (key_table, key_offsets, name_table, name_offsets)
            columns = _scan_results(buf, raw, state, tables, with_ids, desc)
            if isinstance(columns, str):
                return columns
            i = int(state[_scan.S_POS])
        else:
            if key == b"meta" and meta_span is not None:
                return "'meta' repeated"
            end = _scan.skip_value(buf, i, stack, state)
            if end < 0:
                return f"invalid JSON value at byte {i}"
            if key == b"meta":
                meta_span = (i, end)
            i = end
        i = _scan.ws(buf, i)
        if i < n and buf[i] == ord(","):
            i = _scan.ws(buf, i + 1)
            continue
        if i < n and buf[i] == ord("}"):
            break
        return f"no ',' or '}}' at byte {i}"
    if _scan.ws(buf, i + 1) != n:
        return "data after the top-level object"
    if meta_span is None or columns is None:
        return "no 'meta' or no 'results'"
    if state[_scan.S_FLAGS] & _scan.NON_ASCII:  # the scanner let the bytes of strings be
        try:
            codecs.utf_8_decode(buf, "strict", True)
        except UnicodeDecodeError:
            return "not UTF-8"
    try:
        meta = orjson.loads(raw[meta_span[0] : meta_span[1]])
    except orjson.JSONDecodeError:
        return "'meta' is not for orjson"
    if not isinstance(meta, dict):
        return "'meta' is not an object"
    sample_key, counts, parts = columns
    tokens = [raw[a:b].decode() for a, b in sample_key.tolist()]
    key_count = int(state[_scan.S_KEY_COUNT])
    if not with_ids:
        parts = [ScannedPart(*part[:-1], None) for part in parts]
    else:
        parts = [ScannedPart(*part) for part in parts]
    return ScannedFile(raw, meta, tokens, counts, tuple(parts), key_count)


def read_fast(
    path: Path,
    fast: Callable[[ScannedFile], T | None],
    name_field: str,
    names: tuple[str, ...],
    *,
    with_ids: bool = False,
) -> T | None:
    """``fast`` of ``path`` scanned by :func:`scan_file` (memory-mapped, with a progress bar),
    or None when the caller's reference path must read the file: the scanner does not apply,
    or ``fast`` returned None (it found a problem, which the reference path names). Says which
    in a debug message."""
    scanned = scan_file(
        map_input(path), name_field, names, with_ids=with_ids, desc=f"reading {path.name}"
    )
    if isinstance(scanned, str):
        log.debug("%s: read by the reference reader (%s)", path, scanned)
        return None
    result = fast(scanned)
    if result is None:
        log.debug("%s: the fast reader found a problem; the reference reader names it", path)
    return result
