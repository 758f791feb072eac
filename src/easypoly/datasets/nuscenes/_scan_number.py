"""Numba kernels that convert JSON numbers to doubles as Python's ``float()`` does.

Correctly rounded: exactly with one floating-point operation when the decimal mantissa has at
most 15-16 digits and a small exponent (Clinger's fast path), else with a 64 x 128-bit product
by a truncated power of five (the Eisel-Lemire method: the rounding is decided from the product
when the truncation cannot change it, which is all but a 2^-64 fraction of inputs). Numbers it
cannot decide (more than 19 significant digits, an ambiguous product, a result outside the
normal float range) are listed with their byte spans and converted by ``float()`` afterwards.
"""

from __future__ import annotations

import math

import numpy as np

from easypoly._numba import njit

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
def parse_number(buf, i):
    """:func:`_number` for tests: (value, end, status)."""
    return _number(buf, i, len(buf))
