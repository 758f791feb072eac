"""Numba kernel that writes a submission's ``results`` as JSON bytes (the writer's fast path)."""

from __future__ import annotations

from easypoly._numba import njit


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
        o = _copy(out, o, keys, ka, kb)
        out[o] = 58
        out[o + 1] = 91
        o += 2
        for r in range(counts[s]):
            if r > 0:
                out[o] = 44
                o += 1
            o = _copy(out, o, pieces, starts[0], starts[1])
            o = _copy(out, o, keys, ka, kb)
            o = _copy(out, o, pieces, starts[1], starts[2])
            o, p0 = _copy_entry(out, o, center, p0, True)
            o = _copy(out, o, pieces, starts[2], starts[3])
            o, p1 = _copy_entry(out, o, size, p1, True)
            o = _copy(out, o, pieces, starts[3], starts[4])
            o, p2 = _copy_entry(out, o, rotation, p2, True)
            o = _copy(out, o, pieces, starts[4], starts[5])
            o, p3 = _copy_entry(out, o, velocity, p3, True)
            o = _copy(out, o, pieces, starts[5], starts[6])
            o, p5 = _copy_entry(out, o, ids, p5, False)
            o = _copy(out, o, pieces, starts[6], starts[7])
            o = _copy(out, o, names, name_offsets[label[row]], name_offsets[label[row] + 1])
            o = _copy(out, o, pieces, starts[7], starts[8])
            o, p4 = _copy_entry(out, o, score, p4, False)
            o = _copy(out, o, pieces, starts[8], starts[9])
            row += 1
        out[o] = 93
        o += 1
    return o


@njit(boundscheck=False, inline="always")
def _copy(out, o, src, a, b):
    """Write ``src[a:b]`` into ``out`` at ``o``; return the index after it."""
    out[o : o + b - a] = src[a:b]
    return o + b - a


@njit(boundscheck=False, inline="always")
def _copy_entry(out, o, text, p, row):
    """Write the entry of orjson's array text that starts at ``text[p]`` (a row of a 2D
    array's, with ``row``, else a number or string of a 1D array's) into ``out`` at ``o``;
    return the index after it in ``out`` and where the next entry starts in ``text``."""
    q = p
    if row:
        while text[q] != 93:
            q += 1
        nxt = q + 3  # "],["
    else:
        while text[q] != 44 and text[q] != 93:
            q += 1
        nxt = q + 1
    return _copy(out, o, text, p, q), nxt
