"""Reading nuScenes JSON input files: their bytes, parsing, the check that no record was lost."""

from __future__ import annotations

import contextlib
import gc
import json
import os
from collections.abc import Iterator
from pathlib import Path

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
