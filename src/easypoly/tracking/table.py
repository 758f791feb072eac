"""The track table: every live track as one row of a few arrays, fields by name.

Rows are ordered by *filter group* (classes sharing one motion filter, see
:mod:`easypoly.tracking.groups`), each group one contiguous slice ``bounds[g]:bounds[g + 1]``,
so that each group predicts and updates its slice in place. The motion state ``x`` (N, S) and
covariance ``P`` (N, S, S) are padded to the largest state S of the configured models; the
size filters' ring buffers of z, w, l, h are ``size_buf`` (N, W, 4). The scalar fields are
columns of one float block and one int block (so that a births-and-deaths rebuild moves five
arrays, not twenty); the named fields below are views of those columns, written in place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly import _numba
from easypoly._numba import njit

__all__ = ["TrackRows", "TrackTable"]

N_FLOAT, N_INT = 8, 10


def _float(column: int | slice, doc: str) -> property:
    return property(lambda self: self.floats[:, column], doc=doc)


def _int(column: int, doc: str) -> property:
    return property(lambda self: self.ints[:, column], doc=doc)


class _Fields:
    """The named fields: views of the columns of ``floats`` (N, 8) and ``ints`` (N, 10)."""

    floats: np.ndarray
    ints: np.ndarray

    q_scale = _float(0, "(N,) scale of the process noise Q (adaptive noise)")
    r_scale = _float(1, "(N,) scale of the measurement noise R (adaptive noise)")
    size = _float(slice(2, 6), "(N, 4) size estimate z, w, l, h (m)")
    z = _float(slice(2, 3), "(N, 1) the size estimate's z (m)")
    wlh = _float(slice(3, 6), "(N, 3) the size estimate's w, l, h (m)")
    length = _float(4, "(N,) the size estimate's length l (m)")
    score = _float(6, "(N,) life-cycle score")
    mean_score = _float(7, "(N,) online average of the score")
    size_count = _int(0, "(N,) filled slots of the size buffer")
    size_head = _int(1, "(N,) next slot of the size buffer")
    id = _int(2, "(N,) track id")
    label = _int(3, "(N,) class id")
    group = _int(4, "(N,) filter group")
    hits = _int(5, "(N,) matched frames, birth included")
    misses = _int(6, "(N,) consecutive missed frames")
    age = _int(7, "(N,) frames since birth")
    confirmed = _int(8, "(N,) 1 when confirmed, else 0")
    det = _int(9, "(N,) input index (in its frame) of the detection last matched")


@dataclass(eq=False)
class TrackRows(_Fields):
    """Copies of some rows of a table without their covariances and size buffers (for reading
    them out): ``x`` (K, S), ``floats`` (K, 8), ``ints`` (K, 10)."""

    x: np.ndarray
    floats: np.ndarray
    ints: np.ndarray

    @classmethod
    def blank(cls, n: int) -> TrackRows:
        """``n`` rows with no state, floats 1 and ints 0 (to fill by field, e.g. templates)."""
        return cls(np.zeros((n, 0)), np.ones((n, N_FLOAT)), np.zeros((n, N_INT), dtype=np.int64))


@dataclass(eq=False)
class TrackTable(_Fields):
    """N tracks in group order (see the module docstring).

    Attributes:
        x: (N, S) motion states, padded with zeros beyond each group's state size.
        P: (N, S, S) their covariances.
        size_buf: (N, W, 4) size-filter ring buffers of z, w, l, h (NaN: unfilled).
        floats: (N, 8) float block of the fields ``q_scale`` .. ``mean_score``.
        ints: (N, 10) int64 block of the fields ``size_count`` .. ``det``.
        bounds: (G + 1,) group bounds: group g owns rows ``bounds[g]:bounds[g + 1]``.
    """

    x: np.ndarray
    P: np.ndarray
    size_buf: np.ndarray
    floats: np.ndarray
    ints: np.ndarray
    bounds: list[int]

    @classmethod
    def empty(cls, state_dim: int, window: int, n_groups: int) -> TrackTable:
        """A table of no tracks with states of size ``state_dim`` and size buffers of
        ``window`` slots, for ``n_groups`` filter groups."""
        s = state_dim
        return cls(
            np.zeros((0, s)),
            np.zeros((0, s, s)),
            np.zeros((0, window, 4)),
            np.zeros((0, N_FLOAT)),
            np.zeros((0, N_INT), dtype=np.int64),
            [0] * (n_groups + 1),
        )

    @classmethod
    def births(
        cls,
        x: np.ndarray,
        P: np.ndarray,
        size: np.ndarray,
        score: np.ndarray,
        ints: np.ndarray,
        window: int,
    ) -> TrackTable:
        """K new rows (no bounds): states (K, S), covariances (K, S, S), first size estimate
        (K, 4) (also the size buffers' first slot), Q and R scales 1, score and mean score
        ``score`` (K,), int block ``ints`` (K, 10)."""
        k = size.shape[0]
        buf = np.full((k, window, 4), np.nan)
        buf[:, 0] = size
        table = cls(x, P, buf, np.ones((k, N_FLOAT)), ints, bounds=[])
        table.size[:] = size
        table.score[:] = score
        table.mean_score[:] = score
        return table

    def __len__(self) -> int:
        return int(self.ints.shape[0])

    def rows(self, index: np.ndarray) -> TrackRows:
        """The rows ``index`` (K,) int (ascending: they stay in group order)."""
        return TrackRows(self.x[index], self.floats[index], self.ints[index])

    @property
    def nbytes(self) -> int:
        """Bytes held by the arrays."""
        return sum(a.nbytes for a in (self.x, self.P, self.size_buf, self.floats, self.ints))

    def regroup(self, keep: np.ndarray, births: TrackTable, n_groups: int) -> TrackTable:
        """The table of the rows ``keep`` (N,) bool and the ``births`` (their ``group`` set),
        sorted by group (stable: survivors, then births, in order), with its bounds."""
        if _numba.enabled():
            n_old, s, w = keep.size, self.x.shape[1], self.size_buf.shape[1]
            b = births
            *arrays, bounds = _regroup_kernel(
                keep,
                self.group,
                b.group,
                n_groups,
                self.x,
                self.P.reshape(n_old, s * s),
                self.size_buf.reshape(n_old, w * 4),
                self.floats,
                self.ints,
                b.x,
                b.P.reshape(-1, s * s),
                b.size_buf.reshape(-1, w * 4),
                b.floats,
                b.ints,
            )
            x, P, buf, floats, ints = arrays
            n = x.shape[0]
            P, buf = P.reshape(n, s, s), buf.reshape(n, w, 4)
            return TrackTable(x, P, buf, floats, ints, bounds.tolist())
        survivors = np.flatnonzero(keep)
        k = len(births)
        merged_group = np.concatenate([self.group[survivors], births.group])
        order = np.argsort(merged_group, kind="stable")
        index = np.concatenate([survivors, np.arange(keep.size, keep.size + k)])[order]
        arrays = [
            np.concatenate([mine, theirs])[index]
            for mine, theirs in zip(self._arrays(), births._arrays(), strict=True)
        ]
        table = TrackTable(*arrays, bounds=[])
        table.bounds = np.searchsorted(table.group, np.arange(n_groups + 1)).tolist()
        return table

    def _arrays(self) -> tuple[np.ndarray, ...]:
        return self.x, self.P, self.size_buf, self.floats, self.ints


@njit(boundscheck=False)
def _regroup_kernel(keep, group, new_group, n_groups, x, P, buf, f, i, bx, bP, bbuf, bf, bi):
    """numba twin of the numpy path of :meth:`TrackTable.regroup` on 2-D views of the table
    arrays (old rows, then birth rows): the new arrays and the group bounds (n_groups + 1,)."""
    n_old, k = keep.shape[0], new_group.shape[0]
    bounds = np.zeros(n_groups + 1, dtype=np.int64)
    for r in range(n_old):
        if keep[r]:
            bounds[group[r] + 1] += 1
    for r in range(k):
        bounds[new_group[r] + 1] += 1
    for g in range(n_groups):
        bounds[g + 1] += bounds[g]
    src = np.empty(bounds[n_groups], dtype=np.int64)
    pos = bounds[:n_groups].copy()
    for r in range(n_old):
        if keep[r]:
            src[pos[group[r]]] = r
            pos[group[r]] += 1
    for r in range(k):
        src[pos[new_group[r]]] = n_old + r
        pos[new_group[r]] += 1
    return (
        _take_rows(x, bx, src),
        _take_rows(P, bP, src),
        _take_rows(buf, bbuf, src),
        _take_rows(f, bf, src),
        _take_rows(i, bi, src),
        bounds,
    )


@njit(boundscheck=False)
def _take_rows(old, new, src):
    """Rows ``src`` of ``old`` stacked on ``new`` (2-D arrays with equal columns)."""
    n_old = old.shape[0]
    out = np.empty((src.shape[0], old.shape[1]), dtype=old.dtype)
    for r in range(src.shape[0]):
        q = src[r]
        if q < n_old:
            out[r] = old[q]
        else:
            out[r] = new[q - n_old]
    return out
