"""Which box pairs are worth comparing: class masks and centre-distance gates.

Gating finds the candidate pairs without forming the (M, N) distance matrix: boxes of b are
sorted by x, and each box of a only meets those within ``max_dist`` in x (a sweep), which are
then filtered by the BEV distance, the labels and an optional (M, N) mask.
"""

from __future__ import annotations

import numpy as np

from easypoly import _numba
from easypoly.geometry import _kernels
from easypoly.geometry.corners import as_box7

__all__ = ["center_distance", "class_mask", "candidate_pairs"]


def center_distance(a7: np.ndarray, b7: np.ndarray) -> np.ndarray:
    """(M, N) BEV (x, y) distances between box centres (m)."""
    a, b = as_box7(a7, "a7"), as_box7(b7, "b7")
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])


def class_mask(labels_a: np.ndarray, labels_b: np.ndarray) -> np.ndarray:
    """(M, N) boolean mask, True where the two boxes have the same class id."""
    return np.asarray(labels_a)[:, None] == np.asarray(labels_b)[None, :]


def _sweep_keys(a, b, labels_a, labels_b, max_dist):
    """Sort keys of the sweep: x, or with labels x shifted so that each class gets its own
    stretch of the line, farther apart than the gate."""
    key_a, key_b = a[:, 0], b[:, 0]
    if labels_a is not None:
        x_min = min(key_a.min(), key_b.min())
        stride = max(key_a.max(), key_b.max()) - x_min + 2.0 * max_dist + 1.0
        key_a = (key_a - x_min) + np.asarray(labels_a, dtype=np.float64) * stride
        key_b = (key_b - x_min) + np.asarray(labels_b, dtype=np.float64) * stride
    return key_a, key_b


def _sweep_numpy(a, b, key_a, kb, order, max_dist):
    """numpy twin of ``_kernels.gate_kernel``: (ia, ib, keep) before the distance filter."""
    lo = np.searchsorted(kb, key_a - max_dist, side="left")
    hi = np.searchsorted(kb, key_a + max_dist, side="right")
    counts = hi - lo
    total = int(counts.sum())
    ia = np.repeat(np.arange(a.shape[0], dtype=np.int64), counts)
    start = np.cumsum(counts) - counts
    pos = np.arange(total, dtype=np.int64) - np.repeat(start - lo, counts)
    ib = order[pos].astype(np.int64)
    dx = a[ia, 0] - b[ib, 0]
    dy = a[ia, 1] - b[ib, 1]
    return ia, ib, dx * dx + dy * dy <= max_dist * max_dist


def candidate_pairs(
    a7: np.ndarray,
    b7: np.ndarray,
    *,
    max_dist: float | None = None,
    valid: np.ndarray | None = None,
    labels_a: np.ndarray | None = None,
    labels_b: np.ndarray | None = None,
    backend: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays ``(ia, ib)`` (int64, ``ia`` ascending) of the pairs to compare.

    A pair is kept when its BEV centre distance is <= ``max_dist`` (m; None: no gate), when
    ``valid[ia, ib]`` (an (M, N) bool mask; None: all) and when ``labels_a[ia] == labels_b[ib]``
    (both None: no class mask). ``backend``: "numba" (the sweep as one kernel), "numpy", or
    None: numba if enabled.
    """
    a, b = as_box7(a7, "a7"), as_box7(b7, "b7")
    m, n = a.shape[0], b.shape[0]
    if valid is not None and np.shape(valid) != (m, n):
        raise ValueError(f"valid must have shape {(m, n)}, got {np.shape(valid)}")
    if (labels_a is None) != (labels_b is None):
        raise ValueError("give both labels_a and labels_b, or neither")
    if m == 0 or n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy()

    if max_dist is None:
        if valid is not None:
            ia, ib = np.nonzero(valid)
            ia, ib = ia.astype(np.int64), ib.astype(np.int64)
        else:
            ia = np.repeat(np.arange(m, dtype=np.int64), n)
            ib = np.tile(np.arange(n, dtype=np.int64), m)
        keep = None
    else:
        if backend is None:
            backend = "numba" if _numba.enabled() else "numpy"
        if backend == "numba":
            with_labels = labels_a is not None
            la = np.asarray(labels_a if with_labels else (), dtype=np.float64)
            lb = np.asarray(labels_b if with_labels else (), dtype=np.float64)
            a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
            ia, ib = _kernels.gate_kernel(a, b, la, lb, with_labels, float(max_dist))
            keep = None
        else:
            key_a, key_b = _sweep_keys(a, b, labels_a, labels_b, float(max_dist))
            order = np.argsort(key_b, kind="stable")
            kb = key_b[order]
            ia, ib, keep = _sweep_numpy(a, b, key_a, kb, order, float(max_dist))
        if valid is not None:
            in_valid = np.asarray(valid, dtype=bool)[ia, ib]
            keep = in_valid if keep is None else keep & in_valid
    if labels_a is not None and max_dist is None:
        same = np.asarray(labels_a)[ia] == np.asarray(labels_b)[ib]
        keep = same if keep is None else keep & same
    if keep is not None:
        ia, ib = ia[keep], ib[keep]
    return ia, ib
