"""KITTI 3D MOT evaluation with the protocol of the published AB3DMOT tables.

Re-implemented (vectorised over the whole split) from the behaviour of AB3DMOT's extension of
the KITTI devkit; the rules, per class ``car``, ``pedestrian`` or ``cyclist``:

* rows are loaded when their type contains a class name as a substring: car loads ``Car`` and
  ``Van`` (Van is a neighbouring class: ignored), pedestrian loads ``Pedestrian`` (labels spell
  sitting people ``Person``, which is never loaded), cyclist loads ``Cyclist``; ``DontCare``
  label rows are 2D ignore regions. Rows with track id -1 (other than DontCare) are skipped;
  result rows typed DontCare are skipped.
* ground truth with truncation > 0, occlusion > 2 or of the neighbouring class is ignored
  (neither TP nor FN); there is no height rule on ground truth.
* each tracker box's score is its track's mean score; tracks whose mean is below the score
  threshold are removed.
* per frame, Hungarian matching on ``1 - IoU_3D`` (camera boxes: BEV polygon intersection times
  vertical overlap), pairs with ``1 - IoU <= 1 - threshold``; as many pairs as possible, then
  the least cost. An unmatched tracker box is ignored (not FP) when it is of the neighbouring
  class, its 2D box is at most 25 px tall, or its 2D intersection with a DontCare box over its
  own area exceeds 0.5 (a box once matched at an earlier score threshold is never ignored, as
  in the reference, whose per-box ``valid`` flag persists between thresholds).
* IDS: a non-ignored ground-truth frame matched to an id other than the last id of its
  trajectory, where the previous frame of the trajectory was matched too and no ignored frame
  lies between; FRAG: an id change or a resumption after a gap (the reference's exact rules).
* score thresholds: sort the scores of all true positives (at no threshold) in descending
  order and take those where the recall ``(i + 1) / n_gt`` is nearest to ``k / 40``,
  k = 1, ..., 40; at each, ``sMOTA_k = clip(1 - (FN + FP + IDS - (1 - r_k) n_gt) / (r_k n_gt),
  0, 1)``; sAMOTA, AMOTA and AMOTP are the sums over the reached k divided by 40.
  MOTA, MOTP, IDS, FRAG, FP, FN are reported at the threshold with the best MOTA.

The reference recomputes each track's mean from the already-averaged scores at every threshold
(it overwrites the scores in place), which moves a mean by rounding steps; that sequence of means
is reproduced too. It matters more than its size suggests: each threshold is the mean of one
true-positive track, so when the re-averaged mean of that very track rounds below it, the whole
track drops out at its own threshold, costing ``length / (r_k n_gt)`` of that level's sMOTA
(several sAMOTA points on classes with few, long tracks). ``exact_means=True`` keeps the first
mean of every track for all thresholds instead: the protocol without the rounding artefact.
Result files whose rows of a track all carry one exactly representable score (see
:func:`easypoly.datasets.kitti.run.track_level_scores`) score the same either way.
Figures are fractions (MOTA 0.8624 is the table's 86.24).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from easypoly.datasets.kitti.files import KittiObjects, read_seqmap
from easypoly.eval.kitti.hota import load_pairs
from easypoly.eval.kitti.prepare import CLASS_RULES, ClassData, prepare_class

N_SAMPLE_POINTS = 41  # recall levels 0, 1/40, ..., 1; level 0 is dropped
_BIG = 1e9  # cost of a pair that may not match (as in the reference)


def _match(data: ClassData, kept_box: np.ndarray) -> np.ndarray:
    """Boolean over candidates: the per-frame matching among kept tracker boxes."""
    from scipy.optimize import linear_sum_assignment

    cand = np.nonzero(kept_box[data.cand_tr])[0]
    cg, ct = data.cand_gt[cand], data.cand_tr[cand]
    is_pair = np.zeros(len(data.cand_gt), dtype=bool)
    # A candidate whose gt box and tracker box have no other candidate is its own component.
    alone = (np.bincount(cg, minlength=1)[cg] == 1) & (np.bincount(ct, minlength=1)[ct] == 1)
    is_pair[cand[alone]] = True
    rest = cand[~alone]
    if len(rest):
        frames = data.gt_frame[data.cand_gt[rest]]
        for f in np.unique(frames):
            sel = rest[frames == f]
            rows, r_idx = np.unique(data.cand_gt[sel], return_inverse=True)
            cols, c_idx = np.unique(data.cand_tr[sel], return_inverse=True)
            cost = np.full((len(rows), len(cols)), _BIG)
            cost[r_idx, c_idx] = 1.0 - data.cand_iou[sel]
            pair_of = np.full((len(rows), len(cols)), -1)
            pair_of[r_idx, c_idx] = sel
            r, c = linear_sum_assignment(cost)
            chosen = pair_of[r, c]
            is_pair[chosen[chosen >= 0]] = True
    return is_pair


def _trajectory_counts(data: ClassData, gt_match: np.ndarray) -> tuple[int, int]:
    """(IDS, FRAG) over all ground-truth trajectories, given each gt box's matched id or -1."""
    order = data.traj_order
    g = gt_match[order]
    ign = data.gt_ignored[order]
    traj = data.gt_traj[order]
    n = len(g)
    if n == 0:
        return 0, 0
    start = np.ones(n, dtype=bool)
    start[1:] = traj[1:] != traj[:-1]
    end = np.ones(n, dtype=bool)
    end[:-1] = start[1:]
    all_ignored = np.bincount(traj, weights=~ign) == 0
    counted = ~all_ignored[traj]
    # "last id" state after each position: reset by an ignored frame, set by a matched one.
    event = start | ign | (g != -1)
    value = np.where(start, g, np.where(ign, -1, g))
    last_event = np.maximum.accumulate(np.where(event, np.arange(n), 0))
    state = value[last_event]
    prev_state = np.concatenate([[-1], state[:-1]])
    prev_g = np.concatenate([[-1], g[:-1]])
    next_g = np.concatenate([g[1:], [-1]])
    step = counted & ~start & ~ign & (g != -1)
    ids = step & (prev_state != g) & (prev_state != -1) & (prev_g != -1)
    frag_mid = step & ~end & (prev_g != g) & (prev_state != -1) & (next_g != -1)
    frag_end = step & end & (prev_g != g)
    return int(ids.sum()), int(frag_mid.sum() + frag_end.sum())


@dataclass
class _Pass:
    tp: int
    fn: int
    fp: int
    ids: int
    frag: int
    n_gt: int
    cost: float
    tp_scores: np.ndarray

    def mota(self) -> float:
        return 1.0 - (self.fn + self.fp + self.ids) / self.n_gt if self.n_gt else np.nan

    def motp(self) -> float:
        return self.cost / self.tp if self.tp else 0.0

    def smota(self, recall: float) -> float:
        if not self.n_gt:
            return np.nan
        err = self.fn + self.fp + self.ids - (1.0 - recall) * self.n_gt
        return min(1.0, max(0.0, 1.0 - err / (recall * self.n_gt)))


def _run_pass(
    data: ClassData, track_mean: np.ndarray, score_threshold: float, valid: np.ndarray
) -> _Pass:
    """One evaluation at a score threshold; updates the persistent ``valid`` flags in place."""
    box_mean = track_mean[data.tr_track]
    kept = box_mean >= score_threshold
    is_pair = _match(data, kept)
    pg, pt = data.cand_gt[is_pair], data.cand_tr[is_pair]
    valid[pt] = True
    gt_match = np.full(len(data.gt_frame), -1, dtype=np.int64)
    gt_match[pg] = data.tr_id[pt]
    matched_gt = gt_match != -1
    ignored_fn = int(np.sum(data.gt_ignored & ~matched_gt))
    tp = len(pg)
    n_ignored_tr = int(np.sum(kept & ~valid & data.tr_ignorable))
    ids, frag = _trajectory_counts(data, gt_match)
    return _Pass(
        tp=tp,
        fn=len(gt_match) - tp - ignored_fn,
        fp=int(kept.sum()) - tp - n_ignored_tr,
        ids=ids,
        frag=frag,
        n_gt=int(np.sum(~data.gt_ignored)),
        cost=float(np.sum(data.cand_iou[is_pair])),
        tp_scores=box_mean[pt],
    )


def _sequential_mean(rows: list[np.ndarray]) -> np.ndarray:
    """Mean of each array, summed left to right as Python's ``sum`` does."""
    if not rows:
        return np.zeros(0)
    lengths = np.array([len(r) for r in rows])
    table = np.zeros((len(rows), lengths.max()))
    for i, r in enumerate(rows):
        table[i, : len(r)] = r
    acc = np.zeros(len(rows))
    for j in range(table.shape[1]):
        acc = acc + table[:, j]
    return acc / lengths


def _repeat_mean(mean: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The mean of ``lengths`` copies of each value, summed sequentially (rounding included)."""
    acc = np.zeros_like(mean)
    for j in range(int(lengths.max()) if len(lengths) else 0):
        acc = acc + np.where(j < lengths, mean, 0.0)
    return acc / np.maximum(lengths, 1)


def recall_thresholds(scores: np.ndarray, num_gt: int) -> tuple[list[float], list[float]]:
    """Score thresholds and their recall levels (k / 40), as the reference samples them."""
    scores = np.sort(np.asarray(scores, dtype=np.float64))[::-1]
    current, thresholds, recalls = 0.0, [], []
    n = len(scores)
    for i, score in enumerate(scores):
        left = (i + 1) / float(num_gt)
        right = (i + 2) / float(num_gt) if i < n - 1 else left
        if (right - current) < (current - left) and i < n - 1:
            continue
        thresholds.append(float(score))
        recalls.append(current)
        current += 1 / (N_SAMPLE_POINTS - 1.0)
    return thresholds[1:], recalls[1:]


def evaluate_class(
    labels: dict[str, KittiObjects],
    results: dict[str, KittiObjects],
    seqmap: list[tuple[str, int]],
    cls: str,
    iou_threshold: float = 0.25,
    min_height: float = 25.0,
    exact_means: bool = False,
) -> dict[str, float]:
    """KITTI 3D MOT figures of one class: sAMOTA, AMOTA, AMOTP, and at the best-MOTA
    threshold MOTA, MOTP, IDS, FRAG, FP, FN, TP, n_gt, score_threshold.

    ``exact_means``: keep each track's first mean score at every threshold instead of the
    reference's re-averaged one (see the module docstring). Without ground truth of the class
    (none counted: ``n_gt`` 0) the rates sAMOTA, AMOTA, AMOTP, MOTA and MOTP are undefined:
    NaN (the counts stay: FP counts the class's result boxes)."""
    if cls not in CLASS_RULES:
        raise ValueError(f"class must be one of {', '.join(CLASS_RULES)}, got {cls!r}")
    data = prepare_class(labels, results, seqmap, cls, iou_threshold, min_height)
    lengths = np.array([len(s) for s in data.track_scores], dtype=np.int64)
    mean = _sequential_mean(data.track_scores)
    valid = np.zeros(len(data.tr_frame), dtype=bool)

    def next_mean() -> np.ndarray:
        nonlocal mean
        current = mean
        if not exact_means:
            mean = _repeat_mean(mean, lengths)
        return current

    first = _run_pass(data, next_mean(), -10000.0, valid)
    thresholds, recalls = recall_thresholds(first.tp_scores, first.tp + first.fn)
    s_mota = mota = motp = 0.0
    best_mota, best_threshold = 0.0, -10000.0
    for th, rec in zip(thresholds, recalls, strict=True):
        p = _run_pass(data, next_mean(), th, valid)
        s_mota += p.smota(rec)
        mota += p.mota()
        motp += p.motp()
        if p.mota() > best_mota:
            best_mota, best_threshold = p.mota(), th
    best = _run_pass(data, next_mean(), best_threshold, valid)
    k = N_SAMPLE_POINTS - 1
    if not best.n_gt:
        s_mota = mota = motp = np.nan
    return {
        "sAMOTA": s_mota / k,
        "AMOTA": mota / k,
        "AMOTP": motp / k,
        "MOTA": best.mota(),
        "MOTP": best.motp() if best.n_gt else np.nan,
        "IDS": best.ids,
        "FRAG": best.frag,
        "FP": best.fp,
        "FN": best.fn,
        "TP": best.tp,
        "n_gt": best.n_gt,
        "score_threshold": best_threshold,
    }


def evaluate_kitti(
    labels_dir: str | os.PathLike[str],
    results_dir: str | os.PathLike[str],
    seqmap_path: str | os.PathLike[str],
    classes: tuple[str, ...] = ("car", "pedestrian", "cyclist"),
    iou_threshold: float = 0.25,
    exact_means: bool = False,
) -> dict[str, dict[str, float]]:
    """Evaluate result files against labels over a seqmap -> {class: figures}."""
    seqmap = read_seqmap(seqmap_path)
    labels, results = load_pairs(labels_dir, results_dir, seqmap)
    return {
        c: evaluate_class(labels, results, seqmap, c, iou_threshold, exact_means=exact_means)
        for c in classes
    }


__all__ = ["evaluate_class", "evaluate_kitti", "recall_thresholds"]
