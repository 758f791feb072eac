"""Matchers: pair detections (rows) with tracks (columns) on a cost matrix.

Conventions shared by every matcher (py-motmetrics semantics):

* ``cost`` is a (D, T) array-like, D detections by T tracks, typically ``1 - similarity``.
  ``inf``, ``-inf`` and ``NaN`` mean *may not pair*. The input is never modified.
* A pair is *allowed* when its cost is finite and ``cost <= threshold`` (equality is allowed, as
  in the paper's eq. 3). ``threshold=inf`` disables the threshold.
* Empty inputs (D = 0 or T = 0) are fine and give no matches.
* Results are deterministic: ties are broken by the smaller (detection, track) index in
  row-major order, and every output array is sorted by detection (resp. track) index.

Matchers:

* :func:`hungarian` -- optimal assignment with the threshold applied *inside* the solver:
  pairs above the threshold are forbidden before solving. It returns a matching of maximum
  cardinality among the allowed pairs and, among those, of minimum total cost. It and DTO
  solve through :func:`easypoly.association.solve.assign_pairs`, the tracker's solver.
* :func:`greedy` -- global greedy by ascending cost.
* :func:`mnn` -- mutual nearest neighbours.
* :func:`dto_slice` / :func:`dto` -- the paper's Dynamic Track-Oriented association (eq. 1-5):
  optimal assignment on each class slice first, *then* pairs whose cost exceeds the class's
  threshold are dropped; the union over classes is the result.

Every per-block matcher has the signature ``(cost, threshold) -> MatchResult`` and is registered
by name in :data:`MATCHERS` (``"hungarian"``, ``"greedy"``, ``"mnn"``, ``"dto"``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from easypoly.association.solve import assign_pairs

__all__ = [
    "MATCHERS",
    "MatchResult",
    "Matcher",
    "dto",
    "dto_slice",
    "get_matcher",
    "greedy",
    "hungarian",
    "mnn",
    "register_matcher",
]


@dataclass(frozen=True, slots=True, eq=False)
class MatchResult:
    """Outcome of one association.

    Attributes:
        matches: (K, 2) int64 pairs ``[detection index, track index]``, sorted by detection.
        unmatched_dets: (D - K,) int64 detection indices without a track, ascending.
        unmatched_trks: (T - K,) int64 track indices without a detection, ascending.
    """

    matches: np.ndarray
    unmatched_dets: np.ndarray
    unmatched_trks: np.ndarray

    @classmethod
    def from_pairs(
        cls, rows: np.ndarray, cols: np.ndarray, n_dets: int, n_trks: int
    ) -> MatchResult:
        """Build a result from matched row and column indices of a (n_dets, n_trks) problem."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        cols = np.asarray(cols, dtype=np.int64).reshape(-1)
        order = np.argsort(rows, kind="stable")
        matches = np.stack([rows[order], cols[order]], axis=1).reshape(-1, 2)
        det_free = np.ones(n_dets, dtype=bool)
        det_free[rows] = False
        trk_free = np.ones(n_trks, dtype=bool)
        trk_free[cols] = False
        return cls(matches, np.flatnonzero(det_free), np.flatnonzero(trk_free))

    @classmethod
    def unmatched(cls, n_dets: int, n_trks: int) -> MatchResult:
        """A result with no pairs: every detection and every track unmatched."""
        return cls.from_pairs(np.zeros(0, np.int64), np.zeros(0, np.int64), n_dets, n_trks)

    @property
    def n_dets(self) -> int:
        """Number of detections of the problem."""
        return len(self.matches) + len(self.unmatched_dets)

    @property
    def n_trks(self) -> int:
        """Number of tracks of the problem."""
        return len(self.matches) + len(self.unmatched_trks)

    def remap(self, det_index: np.ndarray, trk_index: np.ndarray) -> MatchResult:
        """Translate local indices to global ones: local detection i becomes ``det_index[i]``.

        ``det_index`` (D,) and ``trk_index`` (T,) are int arrays; the result is re-sorted.
        """
        det_index = np.asarray(det_index, dtype=np.int64).reshape(-1)
        trk_index = np.asarray(trk_index, dtype=np.int64).reshape(-1)
        if det_index.size != self.n_dets or trk_index.size != self.n_trks:
            raise ValueError(
                f"remap needs {self.n_dets} detection and {self.n_trks} track indices, got "
                f"{det_index.size} and {trk_index.size}"
            )
        rows = det_index[self.matches[:, 0]]
        cols = trk_index[self.matches[:, 1]]
        order = np.argsort(rows, kind="stable")
        return MatchResult(
            np.stack([rows[order], cols[order]], axis=1).reshape(-1, 2),
            np.sort(det_index[self.unmatched_dets]),
            np.sort(trk_index[self.unmatched_trks]),
        )

    def total_cost(self, cost: np.ndarray) -> float:
        """Sum of ``cost`` over the matched pairs."""
        cost = np.asarray(cost, dtype=np.float64)
        return float(cost[self.matches[:, 0], self.matches[:, 1]].sum())


Matcher = Callable[[np.ndarray, float], MatchResult]


def _as_cost(cost: np.ndarray) -> np.ndarray:
    """Validate a (D, T) cost matrix and return it as float64 (a view or a copy, never mutated)."""
    arr = np.asarray(cost, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"cost must be a (D, T) matrix, got shape {arr.shape}")
    return arr


def _as_threshold(threshold: float) -> float:
    value = float(threshold)
    if np.isnan(value):
        raise ValueError("threshold must not be NaN")
    return value


def _cost_and_allowed(cost: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """The validated (D, T) float64 cost and its (D, T) bool mask of the finite pairs not above
    ``threshold``."""
    c = _as_cost(cost)
    tau = _as_threshold(threshold)
    with np.errstate(invalid="ignore"):
        return c, np.isfinite(c) & (c <= tau)


def _assign(cost: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Optimal assignment restricted to ``allowed`` (D, T) pairs of ``cost`` (D, T): maximum
    cardinality, then minimum cost (:func:`~easypoly.association.solve.assign_pairs` on the
    allowed cells). Returns the matched rows and columns."""
    ia, ib = np.nonzero(allowed)
    k = assign_pairs(ia, ib, cost[ia, ib], np.ones(ia.size, dtype=bool), cost.shape)
    return ia[k], ib[k]


def hungarian(cost: np.ndarray, threshold: float = np.inf) -> MatchResult:
    """Optimal assignment with the threshold inside the solver.

    Pairs with ``cost > threshold`` (or non-finite cost) are forbidden before solving; the result
    has the largest possible number of allowed pairs and, among such matchings, the smallest
    total cost.

    Args:
        cost: (D, T) cost matrix.
        threshold: largest cost a pair may have.
    """
    c, allowed = _cost_and_allowed(cost, threshold)
    rows, cols = _assign(c, allowed)
    return MatchResult.from_pairs(rows, cols, *c.shape)


def dto_slice(cost: np.ndarray, threshold: float = np.inf) -> MatchResult:
    """DTO on one class slice (paper eq. 2-3): optimal assignment, *then* the threshold.

    The assignment is solved on every finite pair (eq. 2; non-finite costs may not pair), then
    pairs with ``cost > threshold`` are removed (eq. 3). Unlike :func:`hungarian`, a detection
    whose optimal partner is above the threshold stays unmatched even if another allowed track
    was available.

    Args:
        cost: (D, T) cost matrix of one class.
        threshold: the class's matching threshold tau_c.
    """
    c = _as_cost(cost)
    tau = _as_threshold(threshold)
    rows, cols = _assign(c, np.isfinite(c))
    keep = c[rows, cols] <= tau
    return MatchResult.from_pairs(rows[keep], cols[keep], *c.shape)


def greedy(cost: np.ndarray, threshold: float = np.inf) -> MatchResult:
    """Global greedy matching: take allowed pairs by ascending cost, skipping used rows/columns.

    Ties in cost are taken in row-major (detection, track) order.

    Args:
        cost: (D, T) cost matrix.
        threshold: largest cost a pair may have.
    """
    c, allowed = _cost_and_allowed(cost, threshold)
    n_dets, n_trks = c.shape
    flat = np.flatnonzero(allowed)
    if flat.size == 0:
        return MatchResult.unmatched(n_dets, n_trks)
    order = flat[np.argsort(c.reshape(-1)[flat], kind="stable")]
    det_used = np.zeros(n_dets, dtype=bool)
    trk_used = np.zeros(n_trks, dtype=bool)
    rows: list[int] = []
    cols: list[int] = []
    limit = min(n_dets, n_trks)
    for i, j in zip(*np.divmod(order, n_trks), strict=True):
        if det_used[i] or trk_used[j]:
            continue
        det_used[i] = trk_used[j] = True
        rows.append(int(i))
        cols.append(int(j))
        if len(rows) == limit:
            break
    return MatchResult.from_pairs(np.array(rows, np.int64), np.array(cols, np.int64), *c.shape)


def mnn(cost: np.ndarray, threshold: float = np.inf) -> MatchResult:
    """Mutual nearest neighbours: (i, j) pair when j is i's cheapest track and i is j's cheapest
    detection, and the pair is allowed. Ties pick the smallest index.

    Args:
        cost: (D, T) cost matrix.
        threshold: largest cost a pair may have.
    """
    c, allowed = _cost_and_allowed(cost, threshold)
    n_dets, n_trks = c.shape
    if not allowed.any():
        return MatchResult.unmatched(n_dets, n_trks)
    work = np.where(allowed, c, np.inf)
    row_best = np.argmin(work, axis=1)
    col_best = np.argmin(work, axis=0)
    rows = np.arange(n_dets)
    mutual = (col_best[row_best] == rows) & allowed[rows, row_best]
    return MatchResult.from_pairs(rows[mutual], row_best[mutual], n_dets, n_trks)


def dto(
    cost_by_class: np.ndarray | Sequence[np.ndarray], thresholds: Sequence[float]
) -> MatchResult:
    """The paper's DTO (eq. 1-5) on a class-stacked cost tensor.

    For each class c: ``M_c = Hungarian(C[c])`` (eq. 2), keep the pairs with
    ``C[c][i, j] <= tau_c`` (eq. 3), and return the union over classes (eq. 4-5). Classes are
    independent. The class slices must not compete for the same detection or track (mask pairs
    that do not belong to class c with ``inf`` in ``C[c]``); a union that would pair one
    detection or track twice raises ``ValueError``.

    Args:
        cost_by_class: (N_cls, D, T) tensor, or a sequence of N_cls (D, T) matrices, or a single
            (D, T) matrix (N_cls = 1).
        thresholds: (N_cls,) per-class thresholds tau (a scalar is accepted when N_cls = 1).

    Returns:
        The union of the valid per-class matches, indices into D and T.
    """
    tensor = np.asarray(cost_by_class, dtype=np.float64)
    if tensor.ndim == 2:
        tensor = tensor[None]
    if tensor.ndim != 3:
        raise ValueError(f"cost_by_class must be (N_cls, D, T), got shape {tensor.shape}")
    taus = np.asarray(thresholds, dtype=np.float64).reshape(-1)
    if taus.size != tensor.shape[0]:
        raise ValueError(f"{tensor.shape[0]} class slices but {taus.size} thresholds")
    n_dets, n_trks = tensor.shape[1:]
    parts = [dto_slice(tensor[k], taus[k]).matches for k in range(tensor.shape[0])]
    pairs = np.concatenate(parts, axis=0) if parts else np.zeros((0, 2), np.int64)
    for axis, what in ((0, "detection"), (1, "track")):
        values, counts = np.unique(pairs[:, axis], return_counts=True)
        if (counts > 1).any():
            raise ValueError(
                f"{what} {int(values[counts > 1][0])} is matched in several class slices; "
                "class slices must not share detections or tracks (mask them with inf)"
            )
    return MatchResult.from_pairs(pairs[:, 0], pairs[:, 1], n_dets, n_trks)


#: Per-block matchers by registered name; each is ``(cost (D, T), threshold) -> MatchResult``.
MATCHERS: dict[str, Matcher] = {
    "hungarian": hungarian,
    "greedy": greedy,
    "mnn": mnn,
    "dto": dto_slice,
}


def register_matcher(name: str, matcher: Matcher) -> Matcher:
    """Add ``matcher`` to :data:`MATCHERS` under ``name`` (a name can be registered once); the
    config then accepts it as ``association.matcher``."""
    if name in MATCHERS:
        raise ValueError(f"matcher {name!r} is already registered")
    MATCHERS[name] = matcher
    return matcher


def get_matcher(name: str) -> Matcher:
    """Return the registered matcher ``name``; ``KeyError`` naming the known ones otherwise."""
    try:
        return MATCHERS[name]
    except KeyError:
        raise KeyError(f"unknown matcher {name!r}; known: {', '.join(sorted(MATCHERS))}") from None
