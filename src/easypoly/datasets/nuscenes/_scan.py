"""The numba fast path of the nuScenes JSON readers: statuses, scanner state, JSON token kernels.

The fast path of :mod:`easypoly.datasets.nuscenes.detections` and ``submission_reader``: one
pass over the file's bytes fills the box columns (translation, size, rotation, velocity, score,
class code, tracking-id spans) without building a Python object per record. It only ever *accepts*
what it fully understands: valid JSON whose ``results`` records carry each known field once,
with plain (escape-free) tokens and class names and numbers where numbers go. Anything else
(a syntax error, a missing or repeated field, a string where a number goes, NaN, an escaped
token...) makes it give up (status :data:`BAIL`), and the reader parses the file again with
the reference path (orjson and the per-record checks), which finds and names the problem.
So the errors and warnings are the reference path's, and the fast path need only be right on
the files it accepts: there it gives the same arrays (tests compare them).

The kernels, by module: this one (statuses, the state vector, whitespace, strings, any JSON
value), ``_scan_number`` (numbers), ``_scan_records`` (the records of ``results``) and
``_assemble`` (the writer's fast path); they are called from ``_scan_file`` (the top-level
object) and ``_scan_threads`` (``results``, in one or two threads).

Without numba (not installed, or ``EASYPOLY_DISABLE_NUMBA``) the readers use the reference
path only: a byte loop in plain Python would take minutes.
"""

from __future__ import annotations

import numpy as np

from easypoly._numba import njit
from easypoly.datasets.nuscenes._scan_number import _number

# kernel status
DONE = 0  #: the ``results`` object was read to its closing brace
PAUSE = 1  #: stopped after a sample at the byte budget: call again to go on
FULL_RECORDS = 2  #: the record arrays are full: grow them and call again (the sample again)
BAIL = 3  #: not handled here (or invalid): use the reference path
FULL_SLOW = 4  #: the list of numbers left to ``float()`` is full
FULL_SAMPLES = 5  #: the sample arrays are full

# state vector (int64) shared with the caller: the position and the counts so far
S_POS, S_NEED_MEMBER, S_RECORDS, S_SAMPLES, S_SLOW, S_KEY_COUNT, S_FAIL_AT, S_FLAGS = range(8)
STATE_SIZE = 8
#: bits of ``_string_end``'s flags (and of ``state[S_FLAGS]``, their union over the strings)
ESCAPED = 1
NON_ASCII = 2

#: columns of the slow-number list: record, column (0-2 translation, 3-5 size, 6-9 rotation,
#: 10-11 velocity, 12 score), start and end byte
SCORE_COLUMN = 12

_SAMPLE_TOKEN = np.frombuffer(b"sample_token", dtype=np.uint8).copy()


@njit(boundscheck=False)
def _ws(buf, i, n):
    while i < n:
        c = buf[i]
        if c == 32 or c == 10 or c == 13 or c == 9:
            i += 1
        else:
            break
    return i


@njit(boundscheck=False)
def _string_end(buf, i, n):
    """``buf[i]`` is an opening quote: (index after the closing quote, flags: ``ESCAPED`` if
    the string has escapes, ``NON_ASCII`` if it has bytes above 127, whose UTF-8 the caller
    checks), or (-1, ...) if it is not a valid JSON string."""
    i += 1
    flags = 0
    while i < n:
        c = buf[i]
        if c == 34:
            return i + 1, flags
        if c == 92:
            flags |= ESCAPED
            if i + 1 >= n:
                return -1, flags
            d = buf[i + 1]
            if d == 117:  # \uXXXX
                if i + 5 >= n:
                    return -1, flags
                for j in range(i + 2, i + 6):
                    h = buf[j]
                    if not ((48 <= h <= 57) or (65 <= h <= 70) or (97 <= h <= 102)):
                        return -1, flags
                i += 6
            elif d == 34 or d == 92 or d == 47 or d == 98 or d == 102 or d == 110 or d == 114:
                i += 2
            elif d == 116:
                i += 2
            else:
                return -1, flags
        elif c < 32:
            return -1, flags
        else:
            if c > 127:
                flags |= NON_ASCII
            i += 1
    return -1, flags


@njit(boundscheck=False)
def _is_sample_token(buf, a, b):
    """1 if the raw bytes of ``"sample_token"`` (with its quotes) end at the closing quote of
    the string whose contents are ``buf[a:b]``, else 0: its contents are ``sample_token`` or
    end with ``\\"sample_token``. In valid JSON these are the only places where those bytes
    occur, so the counts add up to ``raw.count(b'"sample_token"')``, the reference path's
    check for lost records."""
    m = b - a
    if m != 12 and m < 14:
        return 0
    start = b - 12
    for j in range(12):
        if buf[start + j] != _SAMPLE_TOKEN[j]:
            return 0
    if m == 12 or buf[start - 1] == 34:
        return 1
    return 0


@njit(boundscheck=False)
def _literal(buf, i, n, word):
    """Index after ``word`` (uint8 array) at ``buf[i]``, or -1."""
    m = len(word)
    if i + m > n:
        return -1
    for j in range(m):
        if buf[i + j] != word[j]:
            return -1
    return i + m


_TRUE = np.frombuffer(b"true", dtype=np.uint8).copy()
_FALSE = np.frombuffer(b"false", dtype=np.uint8).copy()
_NULL = np.frombuffer(b"null", dtype=np.uint8).copy()


@njit(boundscheck=False)
def _after_key(buf, i, n, state):
    """Index after the colon of the object member whose key opens at ``buf[i]`` (the key
    counted in ``state`` as :func:`skip_value` counts strings), or -1."""
    if i >= n or buf[i] != 34:
        return -1
    end, flags = _string_end(buf, i, n)
    state[S_FLAGS] |= flags
    if end < 0:
        return -1
    state[S_KEY_COUNT] += _is_sample_token(buf, i + 1, end - 1)
    i = _ws(buf, end, n)
    if i >= n or buf[i] != 58:
        return -1
    return i + 1


@njit(boundscheck=False)
def skip_value(buf, i, stack, state):
    """Index after the JSON value at ``buf[i]`` (whitespace first allowed), validating it, or
    -1; every string equal to ``sample_token`` adds one to ``state[S_KEY_COUNT]``. ``stack``:
    uint8 scratch of the nesting depth allowed (deeper: -1)."""
    n = len(buf)
    depth = 0
    while True:
        # a value is expected at i
        i = _ws(buf, i, n)
        if i >= n:
            return -1
        c = buf[i]
        closed = False  # a scalar or an empty container was read
        if c == 123 or c == 91:  # { [
            if depth >= len(stack):
                return -1
            stack[depth] = c
            depth += 1
            i = _ws(buf, i + 1, n)
            if i >= n:
                return -1
            if (c == 123 and buf[i] == 125) or (c == 91 and buf[i] == 93):
                depth -= 1
                i += 1
                closed = True
            elif c == 123:  # the first key
                i = _after_key(buf, i, n, state)
        elif c == 34:
            end, flags = _string_end(buf, i, n)
            state[S_FLAGS] |= flags
            if end < 0:
                return -1
            state[S_KEY_COUNT] += _is_sample_token(buf, i + 1, end - 1)
            i = end
            closed = True
        elif c == 45 or 48 <= c <= 57:
            _, end, status = _number(buf, i, n)
            if status < 0:
                return -1
            i = end
            closed = True
        elif c == 116:
            i = _literal(buf, i, n, _TRUE)
            closed = True
        elif c == 102:
            i = _literal(buf, i, n, _FALSE)
            closed = True
        elif c == 110:
            i = _literal(buf, i, n, _NULL)
            closed = True
        else:
            return -1
        if i < 0:
            return -1
        if not closed:
            continue
        # after a value: close containers or move to the next element
        while True:
            if depth == 0:
                return i
            i = _ws(buf, i, n)
            if i >= n:
                return -1
            top = stack[depth - 1]
            c = buf[i]
            if c == 44:  # ,
                i = _ws(buf, i + 1, n)
                if top == 123:
                    i = _after_key(buf, i, n, state)
                    if i < 0:
                        return -1
                break  # a value is expected
            if (top == 123 and c == 125) or (top == 91 and c == 93):
                depth -= 1
                i += 1
                continue
            return -1


@njit(boundscheck=False)
def _key_index(buf, a, b, keys, key_offsets):
    """Index of ``buf[a:b]`` in the key table, or -1."""
    m = b - a
    for k in range(len(key_offsets) - 1):
        start = key_offsets[k]
        if key_offsets[k + 1] - start != m:
            continue
        same = True
        for j in range(m):
            if buf[a + j] != keys[start + j]:
                same = False
                break
        if same:
            return k
    return -1


@njit(boundscheck=False)
def _is_ws(c):
    return c == 32 or c == 10 or c == 13 or c == 9


@njit(boundscheck=False)
def ws(buf, i):
    """Index of the first non-whitespace byte at or after ``i`` (``len(buf)`` if none)."""
    return _ws(buf, i, len(buf))


@njit(boundscheck=False)
def string_end(buf, i):
    """:func:`_string_end` for Python callers: (end or -1, flags)."""
    return _string_end(buf, i, len(buf))
