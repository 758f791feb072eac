"""Numba kernels that parse a nuScenes submission's bytes straight into arrays.

The fast path of :mod:`easypoly.datasets.nuscenes.detections` and ``submission``: one pass over
the file's bytes fills the box columns (translation, size, rotation, velocity, score, class
code, tracking-id spans) without building a Python object per record. It only ever *accepts*
what it fully understands: valid JSON whose ``results`` records carry each known field once,
with plain (escape-free) tokens and class names and numbers where numbers go. Anything else
(a syntax error, a missing or repeated field, a string where a number goes, NaN, an escaped
token...) makes it give up (status :data:`BAIL`), and the reader parses the file again with
the reference path (orjson and the per-record checks), which finds and names the problem.
So the errors and warnings are the reference path's, and the fast path need only be right on
the files it accepts: there it gives the same arrays (tests compare them).

Numbers are converted as Python's ``float()`` does (correctly rounded): exactly with one
floating-point operation when the decimal mantissa has at most 15-16 digits and a small
exponent (Clinger's fast path), else with a 64 x 128-bit product by a truncated power of five
(the Eisel-Lemire method: the rounding is decided from the product when the truncation cannot
change it, which is all but a 2^-64 fraction of inputs). Numbers it cannot decide (more than
19 significant digits, an ambiguous product, a result outside the normal float range) are
listed with their byte spans and converted by ``float()`` afterwards.

Without numba (not installed, or ``EASYPOLY_DISABLE_NUMBA``) the readers use the reference
path only: a byte loop in plain Python would take minutes.
"""

from __future__ import annotations

import math

import numpy as np

from easypoly._numba import njit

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

_QMIN = -350
_QMAX = 310
_MASK32 = np.uint64(0xFFFFFFFF)
_ALL_ONES = np.uint64(0xFFFFFFFFFFFFFFFF)
_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U10 = np.uint64(10)
_U32 = np.uint64(32)
_U63 = np.uint64(63)
_TWO53 = np.uint64(1 << 53)
_TWO52 = np.uint64(1 << 52)
_POW10 = np.array([10.0**k for k in range(23)])  # exact doubles
_SAMPLE_TOKEN = np.frombuffer(b"sample_token", dtype=np.uint8).copy()


def _power_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For q in [_QMIN, _QMAX]: 5**q = F * 2**e5 with F in [2**127, 2**128); the high and low
    64-bit words of floor(F), and e5 (computed exactly with Python integers)."""
    hi, lo, e5 = [], [], []
    for q in range(_QMIN, _QMAX + 1):
        if q >= 0:
            n = 5**q
            b = n.bit_length()
            t = n << (128 - b) if b <= 128 else n >> (b - 128)
            e = b - 128
        else:
            d = 5**-q
            b = d.bit_length()
            t = (1 << (127 + b)) // d
            e = -(127 + b)
        hi.append(t >> 64)
        lo.append(t & ((1 << 64) - 1))
        e5.append(e)
    return np.array(hi, dtype=np.uint64), np.array(lo, dtype=np.uint64), np.array(e5)


_T_HI, _T_LO, _E5 = _power_table()


@njit(boundscheck=False)
def _mul128(a, b):
    """(high, low) 64-bit words of the 128-bit product of two uint64."""
    a_lo = a & _MASK32
    a_hi = a >> _U32
    b_lo = b & _MASK32
    b_hi = b >> _U32
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    p3 = a_hi * b_hi
    mid = (p0 >> _U32) + (p1 & _MASK32) + (p2 & _MASK32)
    low = (p0 & _MASK32) | (mid << _U32)
    high = p3 + (p1 >> _U32) + (p2 >> _U32) + (mid >> _U32)
    return high, low


@njit(boundscheck=False)
def decimal_to_float(w, q):
    """(the double nearest to w * 10**q, True), or (0.0, False) when undecided; w uint64."""
    if w == _U0:
        return 0.0, True
    if w <= _TWO53 and -22 <= q <= 22:
        f = float(w)
        if q >= 0:
            return f * _POW10[q], True
        return f / _POW10[-q], True
    if q < _QMIN or q > _QMAX:
        return 0.0, False
    lz = 0
    x = w
    while x < (_U1 << _U63):
        x = x << _U1
        lz += 1
    k = q - _QMIN
    h1, l1 = _mul128(x, _T_HI[k])
    h2, l2 = _mul128(x, _T_LO[k])
    mid = l1 + h2
    upper = h1
    if mid < l1:
        upper = upper + _U1
    if mid == _ALL_ONES:  # a carry from the truncated part could reach the kept bits
        return 0.0, False
    shift = 10 if (upper >> _U63) == _U1 else 9
    m54 = upper >> np.uint64(shift)
    mant = m54 >> _U1
    if (m54 & _U1) == _U1:
        below = upper & ((_U1 << np.uint64(shift)) - _U1)
        exact = 0 <= q <= 55
        if below == _U0 and mid == _U0 and l2 == _U0 and exact:
            if (mant & _U1) == _U1:  # a tie: to even
                mant = mant + _U1
        else:
            mant = mant + _U1
    e2 = shift + 1 + 128 + _E5[k] - lz + q
    if mant == _TWO53:
        mant = _TWO52
        e2 += 1
    if e2 + 52 < -1022 or e2 + 52 > 1023:  # subnormal or overflow: leave it to float()
        return 0.0, False
    return math.ldexp(float(mant), e2), True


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
def _number(buf, i, n):
    """A JSON number at ``buf[i]``: (value, end, status); status 0 converted, 1 valid but left
    to ``float()`` (see the module notes), -1 not a JSON number."""
    negative = False
    if i < n and buf[i] == 45:
        negative = True
        i += 1
    if i >= n:
        return 0.0, i, -1
    c = buf[i]
    w = _U0
    digits = 0
    dropped = 0
    q = 0
    if c == 48:
        i += 1
    elif 49 <= c <= 57:
        while i < n:
            d = buf[i] - 48
            if d < 0 or d > 9:
                break
            if digits < 19:
                w = w * _U10 + np.uint64(d)
                digits += 1
            else:
                dropped += 1
            i += 1
    else:
        return 0.0, i, -1
    if i < n and buf[i] == 46:
        i += 1
        if i >= n or not (48 <= buf[i] <= 57):
            return 0.0, i, -1
        while i < n:
            d = buf[i] - 48
            if d < 0 or d > 9:
                break
            if digits == 0 and d == 0:
                q -= 1
            elif digits < 19:
                w = w * _U10 + np.uint64(d)
                digits += 1
                q -= 1
            else:
                dropped += 1
            i += 1
    if i < n and (buf[i] == 101 or buf[i] == 69):
        i += 1
        sign = 1
        if i < n and (buf[i] == 43 or buf[i] == 45):
            if buf[i] == 45:
                sign = -1
            i += 1
        if i >= n or not (48 <= buf[i] <= 57):
            return 0.0, i, -1
        e = 0
        while i < n and 48 <= buf[i] <= 57:
            if e < 100000:
                e = e * 10 + (buf[i] - 48)
            i += 1
        q += sign * e
    if dropped:
        return 0.0, i, 1
    value, ok = decimal_to_float(w, q)
    if not ok:
        return 0.0, i, 1
    return (-value if negative else value), i, 0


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
                if buf[i] != 34:
                    return -1
                end, flags = _string_end(buf, i, n)
                state[S_FLAGS] |= flags
                if end < 0:
                    return -1
                state[S_KEY_COUNT] += _is_sample_token(buf, i + 1, end - 1)
                i = _ws(buf, end, n)
                if i >= n or buf[i] != 58:
                    return -1
                i += 1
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
                    i += 1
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


#: per key of the table: the first column of its numbers (see the slow-number list) and how
#: many (0: not a number field); the score is a bare number, the others arrays
_FIRST_COLUMN = np.array([0, 0, 3, 6, 10, 0, SCORE_COLUMN, 0], dtype=np.int64)
_WIDTH = np.array([0, 3, 3, 4, 2, 0, 1, 0], dtype=np.int64)


@njit(boundscheck=False)
def _is_ws(c):
    return c == 32 or c == 10 or c == 13 or c == 9


@njit(boundscheck=False, nogil=True)
def scan_results(
    buf,
    state,
    stop,
    keys,
    key_offsets,
    names,
    name_offsets,
    has_id,
    translation,
    size,
    rotation,
    velocity,
    score,
    code,
    id_span,
    sample_key,
    sample_count,
    slow,
    stack,
):
    """Read samples of the ``results`` object from ``state[S_POS]`` (inside the object: at
    its first member, or after a comma when ``state[S_NEED_MEMBER]``), filling the outputs at
    the counts in ``state``; stops after the sample that passes byte ``stop``. Returns a
    status (``DONE``, ``PAUSE``, ``BAIL``, ``FULL_*``; see the module); ``state`` holds
    where to go on (for ``FULL_*``, the start of the sample that did not fit) and, for
    ``BAIL``, the byte where reading stopped (``state[S_FAIL_AT]``).

    Key table (``keys`` bytes, ``key_offsets``): 0 sample_token, 1 translation, 2 size,
    3 rotation, 4 velocity, 5 the class-name field, 6 the score field, 7 the tracking id (read
    only with ``has_id``). ``names``/``name_offsets``: the class names; ``code`` gets the index.
    ``id_span`` (C, 3): start, end and kind (0 string, 1 integer) of each tracking id.

    The per-byte work is written out here rather than in helper functions: a call that passes
    an array costs numba a reference count update (about 15 ns), more than reading a number.
    """
    n = len(buf)
    required = 0x7F if has_id == 0 else 0xFF
    n_keys = 8 if has_id else 7
    n_names = len(name_offsets) - 1
    capacity = translation.shape[0]
    pos = state[S_POS]
    while True:
        rec0 = state[S_RECORDS]
        slow0 = state[S_SLOW]
        count0 = state[S_KEY_COUNT]
        i = pos
        while i < n and _is_ws(buf[i]):
            i += 1
        state[S_FAIL_AT] = i
        if i >= n:
            return BAIL
        if buf[i] == 125:  # }
            if state[S_NEED_MEMBER]:
                return BAIL
            state[S_POS] = i + 1
            return DONE
        if buf[i] != 34:
            return BAIL
        key_end, flags = _string_end(buf, i, n)
        state[S_FLAGS] |= flags
        if key_end < 0 or flags & ESCAPED:
            return BAIL
        s = state[S_SAMPLES]
        if s >= sample_key.shape[0]:
            return FULL_SAMPLES
        key_a = i + 1
        key_b = key_end - 1
        key_len = key_b - key_a
        key_needle = _is_sample_token(buf, key_a, key_b)
        state[S_KEY_COUNT] += key_needle
        i = key_end
        while i < n and _is_ws(buf[i]):
            i += 1
        if i >= n or buf[i] != 58:
            return BAIL
        i += 1
        while i < n and _is_ws(buf[i]):
            i += 1
        if i >= n or buf[i] != 91:
            return BAIL
        i += 1
        while i < n and _is_ws(buf[i]):
            i += 1
        if i >= n:
            return BAIL
        row = rec0
        if buf[i] == 93:
            i += 1
        else:
            while True:  # records
                state[S_FAIL_AT] = i
                if row >= capacity:
                    state[S_RECORDS] = rec0
                    state[S_SLOW] = slow0
                    state[S_KEY_COUNT] = count0
                    return FULL_RECORDS
                if buf[i] != 123:
                    return BAIL
                i += 1
                while i < n and _is_ws(buf[i]):
                    i += 1
                seen = 0
                expect = 0
                while True:  # fields; i at the key's opening quote
                    if i >= n or buf[i] != 34:
                        return BAIL
                    # records usually list their keys in one order: try the next one first
                    k = -1
                    end = -1
                    if expect < n_keys:
                        a = key_offsets[expect]
                        m = key_offsets[expect + 1] - a
                        if i + m + 1 < n and buf[i + 1 + m] == 34:
                            end = i + m + 2
                            for j in range(m):
                                if buf[i + 1 + j] != keys[a + j]:
                                    end = -1
                                    break
                        if end > 0:
                            k = expect
                    if end < 0:
                        end, flags = _string_end(buf, i, n)
                        state[S_FLAGS] |= flags
                        if end < 0 or flags & ESCAPED:
                            return BAIL
                        k = _key_index(buf, i + 1, end - 1, keys, key_offsets)
                        if k >= n_keys:
                            k = -1
                    if k >= 0:
                        if seen & (1 << k):
                            return BAIL
                        seen |= 1 << k
                        expect = k + 1
                    i = end
                    while i < n and _is_ws(buf[i]):
                        i += 1
                    if i >= n or buf[i] != 58:
                        return BAIL
                    i += 1
                    while i < n and _is_ws(buf[i]):
                        i += 1
                    if i >= n:
                        return BAIL
                    width = _WIDTH[k] if k >= 0 else 0
                    if width > 0:  # numbers: translation, size, rotation, velocity, score
                        bracket = k != 6
                        if bracket:
                            if buf[i] != 91:
                                return BAIL
                            i += 1
                        for j in range(width):
                            while i < n and _is_ws(buf[i]):
                                i += 1
                            # a JSON number -> value; status 1: left to float()
                            start = i
                            negative = False
                            if i < n and buf[i] == 45:
                                negative = True
                                i += 1
                            if i >= n:
                                return BAIL
                            c = buf[i]
                            w = _U0
                            digits = 0
                            dropped = 0
                            q = 0
                            if c == 48:
                                i += 1
                            elif 49 <= c <= 57:
                                while i < n:
                                    d = buf[i] - 48
                                    if d < 0 or d > 9:
                                        break
                                    if digits < 19:
                                        w = w * _U10 + np.uint64(d)
                                        digits += 1
                                    else:
                                        dropped += 1
                                    i += 1
                            else:
                                return BAIL
                            if i < n and buf[i] == 46:
                                i += 1
                                if i >= n or not (48 <= buf[i] <= 57):
                                    return BAIL
                                while i < n:
                                    d = buf[i] - 48
                                    if d < 0 or d > 9:
                                        break
                                    if digits == 0 and d == 0:
                                        q -= 1
                                    elif digits < 19:
                                        w = w * _U10 + np.uint64(d)
                                        digits += 1
                                        q -= 1
                                    else:
                                        dropped += 1
                                    i += 1
                            if i < n and (buf[i] == 101 or buf[i] == 69):
                                i += 1
                                sign = 1
                                if i < n and (buf[i] == 43 or buf[i] == 45):
                                    if buf[i] == 45:
                                        sign = -1
                                    i += 1
                                if i >= n or not (48 <= buf[i] <= 57):
                                    return BAIL
                                e = 0
                                while i < n and 48 <= buf[i] <= 57:
                                    if e < 100000:
                                        e = e * 10 + (buf[i] - 48)
                                    i += 1
                                q += sign * e
                            value = 0.0
                            ok = False
                            if dropped == 0:
                                value, ok = decimal_to_float(w, q)
                            if ok:
                                if negative:
                                    value = -value
                            else:
                                t = state[S_SLOW]
                                if t >= slow.shape[0]:
                                    state[S_RECORDS] = rec0
                                    state[S_SLOW] = slow0
                                    state[S_KEY_COUNT] = count0
                                    return FULL_SLOW
                                slow[t, 0] = row
                                slow[t, 1] = _FIRST_COLUMN[k] + j
                                slow[t, 2] = start
                                slow[t, 3] = i
                                state[S_SLOW] = t + 1
                            if k == 1:
                                translation[row, j] = value
                            elif k == 2:
                                size[row, j] = value
                            elif k == 3:
                                rotation[row, j] = value
                            elif k == 4:
                                velocity[row, j] = value
                            else:
                                score[row] = value
                            while i < n and _is_ws(buf[i]):
                                i += 1
                            if i >= n:
                                return BAIL
                            if bracket:
                                if j < width - 1:
                                    if buf[i] != 44:
                                        return BAIL
                                    i += 1
                                elif buf[i] != 93:
                                    return BAIL
                                else:
                                    i += 1
                    elif k == 0:  # the sample token: the bytes of the sample's key
                        state[S_KEY_COUNT] += 1 + key_needle  # the key, its value
                        if buf[i] != 34 or i + key_len + 1 >= n or buf[i + 1 + key_len] != 34:
                            return BAIL  # another token, or the same escaped: the reference
                        for j in range(key_len):
                            if buf[i + 1 + j] != buf[key_a + j]:
                                return BAIL
                        i += key_len + 2
                    elif k == 5:  # the class name
                        c = -1
                        for name in range(n_names):
                            a = name_offsets[name]
                            m = name_offsets[name + 1] - a
                            if buf[i] == 34 and i + m + 1 < n and buf[i + 1 + m] == 34:
                                same = True
                                for j in range(m):
                                    if buf[i + 1 + j] != names[a + j]:
                                        same = False
                                        break
                                if same:
                                    c = name
                                    i += m + 2
                                    break
                        if c < 0:  # unknown or escaped: the reference path
                            return BAIL
                        code[row] = c
                    elif k == 7:
                        if buf[i] == 34:
                            end, flags = _string_end(buf, i, n)
                            state[S_FLAGS] |= flags
                            if end < 0 or flags & ESCAPED:
                                return BAIL
                            id_span[row, 0] = i + 1
                            id_span[row, 1] = end - 1
                            id_span[row, 2] = 0
                            state[S_KEY_COUNT] += _is_sample_token(buf, i + 1, end - 1)
                            i = end
                        else:  # an integer: digits only, no fraction or exponent
                            j = i
                            if buf[j] == 45:
                                j += 1
                            if j >= n or not (48 <= buf[j] <= 57):
                                return BAIL
                            if buf[j] == 48 and (j > i or (j + 1 < n and 48 <= buf[j + 1] <= 57)):
                                return BAIL  # -0 or a leading zero
                            while j < n and 48 <= buf[j] <= 57:
                                j += 1
                            if j < n and (buf[j] == 46 or buf[j] == 101 or buf[j] == 69):
                                return BAIL
                            id_span[row, 0] = i
                            id_span[row, 1] = j
                            id_span[row, 2] = 1
                            i = j
                    elif buf[i] == 34:  # another field, a string
                        end, flags = _string_end(buf, i, n)
                        state[S_FLAGS] |= flags
                        if end < 0:
                            return BAIL
                        state[S_KEY_COUNT] += _is_sample_token(buf, i + 1, end - 1)
                        i = end
                    else:
                        i = skip_value(buf, i, stack, state)
                        if i < 0:
                            return BAIL
                    while i < n and _is_ws(buf[i]):
                        i += 1
                    if i >= n:
                        return BAIL
                    if buf[i] == 44:
                        i += 1
                        while i < n and _is_ws(buf[i]):
                            i += 1
                        continue
                    if buf[i] == 125:
                        i += 1
                        break
                    return BAIL
                if seen != required:
                    return BAIL
                row += 1
                state[S_RECORDS] = row
                while i < n and _is_ws(buf[i]):
                    i += 1
                if i >= n:
                    return BAIL
                if buf[i] == 44:
                    i += 1
                    while i < n and _is_ws(buf[i]):
                        i += 1
                    if i >= n:
                        return BAIL
                    continue
                if buf[i] == 93:
                    i += 1
                    break
                return BAIL
        state[S_RECORDS] = row
        sample_key[s, 0] = key_a
        sample_key[s, 1] = key_b
        sample_count[s] = row - rec0
        state[S_SAMPLES] = s + 1
        while i < n and _is_ws(buf[i]):
            i += 1
        state[S_FAIL_AT] = i
        if i >= n:
            return BAIL
        if buf[i] == 44:
            state[S_NEED_MEMBER] = 1
            pos = i + 1
            state[S_POS] = pos
            if pos >= stop:
                return PAUSE
            continue
        if buf[i] == 125:
            state[S_POS] = i + 1
            return DONE
        return BAIL


@njit(boundscheck=False)
def ws(buf, i):
    """Index of the first non-whitespace byte at or after ``i`` (``len(buf)`` if none)."""
    return _ws(buf, i, len(buf))


@njit(boundscheck=False)
def string_end(buf, i):
    """:func:`_string_end` for Python callers: (end or -1, flags)."""
    return _string_end(buf, i, len(buf))


@njit(boundscheck=False)
def parse_number(buf, i):
    """:func:`_number` for tests: (value, end, status)."""
    return _number(buf, i, len(buf))


# ----------------------------------------------------------------------------- writing


@njit(boundscheck=False)
def assemble_submission(
    out, keys, key_offsets, counts, first, last, pieces, piece_offsets, center, size,
    rotation, velocity, score, ids, names, name_offsets, label,
):  # fmt: skip
    """Write the samples ``first:last`` of a submission's ``results`` as JSON into ``out``
    (uint8, large enough); return the length written.

    For each sample ``key:[record,record,...]``, a comma before each sample but sample 0.
    ``keys``/``key_offsets``: each sample's JSON string; ``counts``: its records (all
    samples). A record is ``pieces[0] key pieces[1] centre pieces[2] size pieces[3] rotation
    pieces[4] velocity pieces[5] id pieces[6] name pieces[7] score pieces[8]``
    (``piece_offsets`` bound each piece), where centre ... velocity are the rows of orjson's
    texts of those arrays (``[[..],[..]]``) for the records of these samples, score and id
    the entries of orjson's ``[..]`` texts, and name the entry ``label[row]`` of ``names``.
    The bytes are the Python writer's.
    """
    o = 0
    # read positions in each text: after "[[" (2D) or "[" (1D)
    p0 = 2
    p1 = 2
    p2 = 2
    p3 = 2
    p4 = 1
    p5 = 1
    row = 0
    starts = piece_offsets
    for s in range(first, last):
        if s > 0:
            out[o] = 44
            o += 1
        ka = key_offsets[s]
        kb = key_offsets[s + 1]
        out[o : o + kb - ka] = keys[ka:kb]
        o += kb - ka
        out[o] = 58
        out[o + 1] = 91
        o += 2
        for r in range(counts[s]):
            if r > 0:
                out[o] = 44
                o += 1
            m = starts[1] - starts[0]
            out[o : o + m] = pieces[starts[0] : starts[1]]
            o += m
            out[o : o + kb - ka] = keys[ka:kb]
            o += kb - ka
            # centre
            m = starts[2] - starts[1]
            out[o : o + m] = pieces[starts[1] : starts[2]]
            o += m
            q = p0
            while center[q] != 93:
                q += 1
            out[o : o + q - p0] = center[p0:q]
            o += q - p0
            p0 = q + 3  # "],["
            # size
            m = starts[3] - starts[2]
            out[o : o + m] = pieces[starts[2] : starts[3]]
            o += m
            q = p1
            while size[q] != 93:
                q += 1
            out[o : o + q - p1] = size[p1:q]
            o += q - p1
            p1 = q + 3
            # rotation
            m = starts[4] - starts[3]
            out[o : o + m] = pieces[starts[3] : starts[4]]
            o += m
            q = p2
            while rotation[q] != 93:
                q += 1
            out[o : o + q - p2] = rotation[p2:q]
            o += q - p2
            p2 = q + 3
            # velocity
            m = starts[5] - starts[4]
            out[o : o + m] = pieces[starts[4] : starts[5]]
            o += m
            q = p3
            while velocity[q] != 93:
                q += 1
            out[o : o + q - p3] = velocity[p3:q]
            o += q - p3
            p3 = q + 3
            # id
            m = starts[6] - starts[5]
            out[o : o + m] = pieces[starts[5] : starts[6]]
            o += m
            q = p5
            while ids[q] != 44 and ids[q] != 93:
                q += 1
            out[o : o + q - p5] = ids[p5:q]
            o += q - p5
            p5 = q + 1
            # name
            m = starts[7] - starts[6]
            out[o : o + m] = pieces[starts[6] : starts[7]]
            o += m
            a = name_offsets[label[row]]
            b = name_offsets[label[row] + 1]
            out[o : o + b - a] = names[a:b]
            o += b - a
            # score
            m = starts[8] - starts[7]
            out[o : o + m] = pieces[starts[7] : starts[8]]
            o += m
            q = p4
            while score[q] != 44 and score[q] != 93:
                q += 1
            out[o : o + q - p4] = score[p4:q]
            o += q - p4
            p4 = q + 1
            m = starts[9] - starts[8]
            out[o : o + m] = pieces[starts[8] : starts[9]]
            o += m
            row += 1
        out[o] = 93
        o += 1
    return o
