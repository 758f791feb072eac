"""JSON parsing of large nuScenes files (millions of small records)."""

from __future__ import annotations

import codecs
import contextlib
import gc
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import orjson

from easypoly.errors import InputError


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector: building millions of small containers (a parsed
    submission) otherwise triggers repeated full collections, about 5x slower."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def load_json(path: str | os.PathLike[str]) -> object:
    """Parse a JSON file (orjson; the stdlib parser as a fallback for NaN/Infinity literals,
    which the validation then reports by record). InputError naming the file if unreadable."""
    return load_json_counting(path, None)[0]


@contextlib.contextmanager
def _input_errors(path: Path) -> Iterator[None]:
    """Raise the OSError of reading the input file ``path`` as an InputError naming it."""
    try:
        yield
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a JSON file") from None
    except OSError as error:
        raise InputError(f"{path}: cannot read ({error.strerror or error})") from None


def read_input(path: str | os.PathLike[str]) -> bytes:
    """The bytes of an input file; InputError naming the file if it cannot be read."""
    path = Path(path)
    with _input_errors(path):
        return path.read_bytes()


def map_input(path: str | os.PathLike[str]):
    """The bytes of an input file for the fast path: a read-only memory map (no copy: reading
    a 600 MB file into a bytes object costs about 0.4 s here, mapping it 0.03 s), or the bytes
    of an empty or unmappable file; InputError naming the file if it cannot be read. The map
    must not be truncated meanwhile (a file replaced by a rename is fine)."""
    import mmap

    path = Path(path)
    with _input_errors(path), open(path, "rb") as handle:
        try:
            return mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
        except (ValueError, OSError):  # empty, or not mappable (a pipe, ...)
            return handle.read()


def load_json_counting(path: str | os.PathLike[str], needle: bytes | None) -> tuple[object, int]:
    """:func:`load_json`, and how often ``needle`` occurs in the file's bytes (0 for None):
    a cheap scan (about 1 GB/s) for :func:`check_no_lost_records`."""
    return parse_json_counting(read_input(path), Path(path), needle)


def parse_json_counting(raw: bytes, path: Path, needle: bytes | None) -> tuple[object, int]:
    """:func:`load_json_counting` of bytes already read from ``path``."""
    count = raw.count(needle) if needle else 0
    with gc_paused():
        try:
            return orjson.loads(raw), count
        except orjson.JSONDecodeError as error:
            try:
                return json.loads(raw), count
            except ValueError:
                raise InputError(f"{path}: invalid JSON: {error}") from None


#: every box record of a submission has this key once
SAMPLE_TOKEN_KEY = b'"sample_token"'


def check_no_lost_records(path: Path, results: dict, key_count: int) -> None:
    """InputError when the JSON parser dropped records: a sample token repeated as a key of
    ``results`` (JSON parsers keep the last copy only) or a key repeated inside a record.

    ``key_count``: the occurrences of :data:`SAMPLE_TOKEN_KEY` in the file, one per record;
    only when they outnumber the parsed records is the file parsed again, slowly, to find the
    repeated key (they can also outnumber them by appearing in other strings: then nothing)."""
    if key_count <= sum(len(v) for v in results.values() if isinstance(v, list)):
        return
    repeated = _first_repeated_key(path.read_bytes())
    if repeated is None:
        return
    key, values = repeated
    if all(isinstance(v, list) for v in values):
        boxes = " + ".join(str(len(v)) for v in values)
        raise InputError(
            f"{path}: sample {key} appears {len(values)} times in 'results' ({boxes} boxes); "
            "JSON readers keep only the last, so the others would be lost silently"
        )
    raise InputError(f"{path}: an object has the key {key!r} {len(values)} times")


class _Repeated(Exception):
    pass


def _first_repeated_key(raw: bytes) -> tuple[str, list] | None:
    """(key, its values) of the first object with a key twice, or None."""

    def hook(pairs: list[tuple[str, object]]) -> dict:
        out = dict(pairs)
        if len(out) != len(pairs):
            seen: set[str] = set()
            key = next(k for k, _ in pairs if k in seen or seen.add(k))
            raise _Repeated(key, [v for k, v in pairs if k == key])
        return out

    try:
        json.loads(raw, object_pairs_hook=hook)
    except _Repeated as repeated:
        return repeated.args[0], repeated.args[1]
    return None


# ----------------------------------------------------------------------------- fast path

#: keys of a box record, in the order of the scanner's key table (``_scan_records.scan_results``)
_RECORD_KEYS = ("sample_token", "translation", "size", "rotation", "velocity")
#: bytes of ``results`` read per scanner call (the progress bar moves between calls)
_SCAN_STEP = 16 << 20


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
    :data:`SAMPLE_TOKEN_KEY` counts them)."""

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


def _grown(array: np.ndarray) -> np.ndarray:
    out = np.empty((2 * array.shape[0], *array.shape[1:]), dtype=array.dtype)
    out[: array.shape[0]] = array
    return out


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
    ``raw``: the file's bytes (or a memory map, :func:`map_input`); ``desc``: the label of a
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


class _Part:
    """One scanner's run over part of the ``results`` object, with its own outputs and state
    (:func:`._scan_records.scan_results`); it grows its arrays as they fill."""

    def __init__(self, buf, state, tables, with_ids: bool, capacity: int) -> None:
        self.buf, self.state, self.tables, self.with_ids = buf, state, tables, with_ids
        capacity = max(1024, capacity)
        self.vectors = [np.empty((capacity, w)) for w in (3, 3, 4, 2)]
        self.score = np.empty(capacity)
        self.code = np.empty(capacity, dtype=np.int64)
        self.id_span = np.empty((capacity if with_ids else 1, 3), dtype=np.int64)
        self.sample_key = np.empty((max(64, capacity // 64), 2), dtype=np.int64)
        self.sample_count = np.empty(self.sample_key.shape[0], dtype=np.int64)
        self.slow = np.empty((1024, 4), dtype=np.int64)
        self.stack = np.zeros(512, dtype=np.uint8)
        self.status = -1
        self.cancelled = False

    @property
    def pos(self) -> int:
        return int(self.state[_scan().S_POS])

    def run(self, stop: int) -> int:
        """Scan on until a sample ends at or past byte ``stop`` (``PAUSE``), the object ends
        (``DONE``) or the scanner gives up (``BAIL``); returns that status."""
        from easypoly.datasets.nuscenes._scan_records import scan_results

        scan = _scan()
        while True:
            status = scan_results(
                self.buf, self.state, stop, *self.tables, int(self.with_ids), *self.vectors,
                self.score, self.code, self.id_span, self.sample_key, self.sample_count,
                self.slow, self.stack,
            )  # fmt: skip
            if status == scan.FULL_SAMPLES:
                self.sample_key, self.sample_count = map(
                    _grown, (self.sample_key, self.sample_count)
                )
            elif status == scan.FULL_SLOW:
                self.slow = _grown(self.slow)
            elif status == scan.FULL_RECORDS:
                self.vectors = [_grown(v) for v in self.vectors]
                self.score, self.code = _grown(self.score), _grown(self.code)
                if self.with_ids:
                    self.id_span = _grown(self.id_span)
            else:
                self.status = status
                return status

    def run_steps(self, end: int, shown=None) -> int:
        """:meth:`run` in steps of :data:`_SCAN_STEP` bytes up to ``end`` (calling ``shown()``
        after each) until a status other than ``PAUSE``, :attr:`cancelled` or ``end``."""
        pause = _scan().PAUSE
        while True:
            status = self.run(min(self.pos + _SCAN_STEP, end))
            if shown is not None:
                shown()
            if status != pause or self.pos >= end or self.cancelled:
                return status

    def run_to_end(self) -> None:
        """Scan to the end of the object (the second thread's job)."""
        self.run_steps(len(self.buf))

    def columns(self) -> list[np.ndarray]:
        """sample_key, sample_count, translation, size, rotation, velocity, score, code,
        id_span of what was read (the numbers left to ``float()`` converted)."""
        scan = _scan()
        rows = int(self.state[scan.S_RECORDS])
        samples = int(self.state[scan.S_SAMPLES])
        numbers = [v[:rows] for v in self.vectors] + [self.score[:rows]]
        starts = (0, 3, 6, 10, scan.SCORE_COLUMN)
        for record, column, a, b in self.slow[: int(self.state[scan.S_SLOW])].tolist():
            which = max(k for k, s in enumerate(starts) if s <= column)
            value = float(bytes(self.buf[a:b]))
            if which == 4:
                numbers[4][record] = value
            else:
                numbers[which][record, column - starts[which]] = value
        ids = self.id_span[:rows] if self.with_ids else self.id_span[:0]
        return [self.sample_key[:samples], self.sample_count[:samples], *numbers,
                self.code[:rows], ids]  # fmt: skip

    def part(self) -> tuple:
        """(samples, translation, size, rotation, velocity, score, code, id_span) of what
        was read, and (sample_key, sample_count)."""
        sample_key, sample_count, *columns = self.columns()
        return (len(sample_count), *columns), (sample_key, sample_count)


def _scan():
    from easypoly.datasets.nuscenes import _scan

    return _scan


#: results objects larger than this are read by two threads, each from one half
PARALLEL_BYTES = 64 << 20


def _split_point(raw: bytes, start: int) -> int | None:
    """A byte after the middle of ``raw[start:]`` that looks like the start of a sample (after
    ``}],``: a record and its sample's list closed, a comma), or None. Only a guess: the first
    half's scanner checks that it ends a sample exactly there before the second half's result
    is used."""
    middle = start + (len(raw) - start) // 2
    found = raw.find(b'}],"', middle, middle + (1 << 20))
    return None if found < 0 else found + 3


def _scan_results(buf, raw, state, tables, with_ids, desc):
    """Run ``_scan_records.scan_results`` over the ``results`` object from ``state`` (with a second
    thread from the middle of a large one): its columns, or a string saying why not.
    ``state`` ends after the object."""
    import threading

    from easypoly import progress

    scan = _scan()
    n = len(buf)
    start = int(state[scan.S_POS])
    split = None
    if n - start > PARALLEL_BYTES and _threads() > 1:
        split = _split_point(raw, start)
    first = _Part(buf, state, tables, with_ids, (n - start) // (512 if split else 256))
    second = thread = None
    if split is not None:
        second_state = np.zeros_like(state)
        second_state[scan.S_POS], second_state[scan.S_NEED_MEMBER] = split, 1
        second = _Part(buf, second_state, tables, with_ids, (n - split) // 256)
        thread = threading.Thread(target=second.run_to_end, name="easypoly-scan", daemon=True)
        thread.start()
    merged = False
    try:
        with progress.bar(
            total=n, desc=desc or "", unit="B", unit_scale=True, show=desc is not None
        ) as bar:

            def shown() -> None:
                ahead = 0 if second is None else max(0, second.pos - split)
                bar.update(first.pos + ahead - bar.n)

            status = first.run_steps(n if split is None else split, shown)
            if second is not None:
                if status == scan.PAUSE and first.pos == split:  # a sample ends there
                    while thread.is_alive():
                        thread.join(0.1)
                        shown()
                    merged = second.status == scan.DONE
                if not merged:  # no sample started there, or an error after it: alone
                    second.cancelled = True
                    thread.join()
                    if status == scan.PAUSE:
                        status = first.run_steps(n, shown)
            bar.update(n - bar.n)
    finally:
        if thread is not None:
            second.cancelled = True  # a no-op once it is done
            thread.join()
    if not merged and status != scan.DONE:
        return f"not read by the fast path at byte {int(state[scan.S_FAIL_AT])}"
    part, (sample_key, sample_count) = first.part()
    parts = [part]
    if merged:  # two parts: concatenating the columns would cost more than reading them
        part, (more_keys, more_counts) = second.part()
        parts.append(part)
        sample_key = np.concatenate([sample_key, more_keys])
        sample_count = np.concatenate([sample_count, more_counts])
        state[scan.S_POS] = second.state[scan.S_POS]
        state[scan.S_KEY_COUNT] += second.state[scan.S_KEY_COUNT]
        state[scan.S_FLAGS] |= second.state[scan.S_FLAGS]
    return sample_key, sample_count, parts


def _threads() -> int:
    """Threads the scanner may use: 2 when a usable core is idle (the load average is below
    the cores less 1/2), else 1. On a busy machine the second thread only competes with the
    first: on the 2 shared cores of the build machine at load 3 it read slower."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover - no load average
        load = 0.0
    return 2 if cores >= 2 and load < cores - 0.5 else 1
