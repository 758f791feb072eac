"""Numba kernel that reads the records of a submission's ``results`` object into box columns."""

from __future__ import annotations

import numpy as np

from easypoly._numba import njit
from easypoly.datasets.nuscenes._scan import (
    BAIL,
    DONE,
    ESCAPED,
    FULL_RECORDS,
    FULL_SAMPLES,
    FULL_SLOW,
    PAUSE,
    S_FAIL_AT,
    S_FLAGS,
    S_KEY_COUNT,
    S_NEED_MEMBER,
    S_POS,
    S_RECORDS,
    S_SAMPLES,
    S_SLOW,
    SCORE_COLUMN,
    _is_sample_token,
    _is_ws,
    _key_index,
    _string_end,
    skip_value,
)
from easypoly.datasets.nuscenes._scan_number import _U0, _U10, decimal_to_float

#: per key of the table: the first column of its numbers (see the slow-number list) and how
#: many (0: not a number field); the score is a bare number, the others arrays
_FIRST_COLUMN = np.array([0, 0, 3, 6, 10, 0, SCORE_COLUMN, 0], dtype=np.int64)
_WIDTH = np.array([0, 3, 3, 4, 2, 0, 1, 0], dtype=np.int64)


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
    status (``DONE``, ``PAUSE``, ``BAIL``, ``FULL_*``; see :mod:`._scan`); ``state`` holds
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
                            # a JSON number -> value, as _scan_number._number (calling it, even
                            # inline="always", makes this kernel 15 % slower); status 1: left
                            # to float()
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
