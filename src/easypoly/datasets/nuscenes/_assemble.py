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
