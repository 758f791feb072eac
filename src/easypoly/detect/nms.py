"""Batched torch NMS for detector heads: Circle, greedy, Gaussian Soft- and hierarchical NMS.

CNMSMM's hierarchical NMS is Circle NMS, then Gaussian Soft-NMS, then the score threshold.

Inputs: ``boxes`` (B, N, 7+) rows ``x, y, z, w, l, h, yaw`` (m, rad), ``scores`` (B, N),
``labels`` (B, N) int class ids, optional ``valid`` (B, N) bool for padded batches; unbatched
(N, 7+), (N,), (N,) inputs give unbatched outputs. Per-class parameters are a number or a
sequence / tensor indexed by class id. Every function works on the inputs' device.

The exact rules (a numpy / numba twin follows them to give the same result):

- **Classes**: boxes interact only with boxes of the same sample and the same label; a
  parameter of a pair is that of their class. Invalid boxes (``valid`` false, NaN score) take
  no part and are never kept.
- **Order**: by score, highest first; equal scores: lower input index first.
- **Circle NMS** (centre-distance greedy NMS, CenterPoint's): walk the order; a box not yet
  suppressed is kept and suppresses every later box of its class whose BEV centre distance d
  satisfies ``d <= radius`` (d^2 <= radius^2). A negative or NaN radius turns it off for the
  class. CenterPoint's ``min_radius`` values are compared with d^2, not d: pass
  ``radius = sqrt(min_radius)`` to reproduce a CenterPoint config.
- **Greedy NMS**: the same walk, suppressing later boxes of the class with rotated IoU
  ``> iou_threshold`` (strict, as ``torchvision.ops.nms``); NaN turns it off.
- **Gaussian Soft-NMS** (Bodla et al. 2017): repeat: among the boxes not yet selected whose
  current score is ``>= score_threshold``, select the one with the highest current score (ties:
  lower index); multiply the current score of every unselected box of its class by
  ``exp(-IoU^2 / sigma)`` (rotated BEV IoU, or 3D with ``iou="3d"``). Stop when no box is left
  at or above the threshold. Kept: the selected boxes (final score ``>= score_threshold``).
  Boxes that fall below the threshold are never selected, so they decay nobody; as they
  could only decay boxes already below the threshold, the output is that of the unpruned
  algorithm followed by the threshold.
- **Hierarchical NMS**: Circle NMS on the boxes with score ``>= score_threshold``, then
  Gaussian Soft-NMS on its survivors, then the threshold. Decay only lowers scores and a box
  only suppresses or decays lower-scored ones, so thresholding first gives exactly the output
  of thresholding last (as the paper orders it) while doing less work. Optional
  ``pre_max_size`` keeps only the first that many boxes of each sample (in the order above)
  before Circle NMS; ``post_max_size`` keeps the best that many by final score.

Both loops run in parallel rounds, not box by box, and give the sequential result:

- greedy suppression: in each round the boxes suppressed by a kept box are removed and the
  boxes that no undecided box can suppress are kept; the first undecided box is always
  decided, so the result is the sequential greedy result exactly;
- Soft-NMS: in each round every candidate that comes first (current score, then index) among
  the candidates overlapping it (IoU > 0, same class) is selected, and its overlapping boxes
  are decayed by the product of the selected boxes' factors. The sequential loop selects such
  a local maximum before any box overlapping it and with the same score (its score can only
  drop when a box overlapping it is selected, and none can overtake it first), and decays
  commute, so the outcome is the same up to the rounding of the products' order; the rounds
  number the longest chain of overlapping boxes, not the boxes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from easypoly.detect.geometry import iou_3d, iou_bev

__all__ = ["NMSResult", "circle_nms", "greedy_nms", "hierarchical_nms", "soft_nms"]

PerClass = float | Sequence[float] | Tensor


@dataclass(frozen=True)
class NMSResult:
    """``keep`` (B, N) bool: kept boxes; ``scores`` (B, N): final scores (decayed by Soft-NMS;
    the input score where a box was never decayed). Unbatched inputs give (N,) fields."""

    keep: Tensor
    scores: Tensor

    def indices(self) -> list[Tensor] | Tensor:
        """Per sample, the kept indices by final score, highest first (ties: lower index)."""
        keep = self.keep if self.keep.dim() == 2 else self.keep[None]
        scores = self.scores if self.scores.dim() == 2 else self.scores[None]
        out = []
        for k, s in zip(keep, scores, strict=True):
            idx = torch.nonzero(k, as_tuple=True)[0]
            order = torch.sort(s[idx], descending=True, stable=True).indices
            out.append(idx[order])
        return out if self.keep.dim() == 2 else out[0]


def _prepare(
    boxes: Tensor, scores: Tensor, labels: Tensor, valid: Tensor | None
) -> tuple[Tensor, Tensor, Tensor, Tensor, bool]:
    unbatched = boxes.dim() == 2
    if unbatched:
        boxes, scores, labels = boxes[None], scores[None], labels[None]
        valid = None if valid is None else valid[None]
    if boxes.dim() != 3 or boxes.shape[-1] < 7:
        raise ValueError(f"boxes must be (B, N, 7+) or (N, 7+), got {tuple(boxes.shape)}")
    if scores.shape != boxes.shape[:2] or labels.shape != boxes.shape[:2]:
        raise ValueError(
            f"scores {tuple(scores.shape)} and labels {tuple(labels.shape)} must be "
            f"{tuple(boxes.shape[:2])}"
        )
    if labels.is_floating_point():
        raise TypeError("labels must be an integer tensor")
    ok = ~torch.isnan(scores)
    if valid is not None:
        if valid.shape != scores.shape:
            raise ValueError(f"valid {tuple(valid.shape)} must be {tuple(scores.shape)}")
        ok = ok & valid.to(torch.bool)
    return boxes, scores, labels, ok, unbatched


def _per_box(value: PerClass, labels: Tensor, valid: Tensor, dtype, name: str) -> Tensor:
    """A scalar or per-class parameter as a (B, N) tensor of each box's class value."""
    table = torch.as_tensor(value, dtype=dtype, device=labels.device)
    if table.dim() == 0:
        return table.expand(labels.shape)
    if table.dim() != 1:
        raise ValueError(f"{name} must be a number or a 1-D per-class sequence")
    lab = torch.where(valid, labels, torch.zeros_like(labels))
    if lab.numel() and (int(lab.min()) < 0 or int(lab.max()) >= table.shape[0]):
        raise ValueError(
            f"{name} has {table.shape[0]} classes; labels span {int(lab.min())}..{int(lab.max())}"
        )
    return table[lab]


def _rank(scores: Tensor, valid: Tensor) -> Tensor:
    """(B, N) position of each box in its sample's order (valid first, score desc, index asc)."""
    key = torch.where(valid, scores, torch.full_like(scores, -torch.inf))
    order = torch.sort(key, dim=1, descending=True, stable=True).indices
    # Then the valid ones first, keeping that order (-inf scores may be valid).
    order = torch.gather(
        order, 1, torch.sort((~valid).gather(1, order).to(torch.int8), dim=1, stable=True).indices
    )
    rank = torch.empty_like(order)
    rank.scatter_(1, order, torch.arange(order.shape[1], device=order.device).expand_as(order))
    return rank


def _greedy(suppress: Tensor, valid: Tensor) -> Tensor:
    """Sequential greedy keep mask (B, N) from ``suppress`` (B, N, N): [b, i, j] true when box i,
    if kept, suppresses box j (only pairs with i before j in the order)."""
    kept = torch.zeros_like(valid)
    removed = ~valid
    while True:
        undecided = ~kept & ~removed
        if not bool(undecided.any()):
            return kept
        removed = removed | (undecided & (suppress & kept[:, :, None]).any(dim=1))
        undecided = ~kept & ~removed
        blocked = (suppress & undecided[:, :, None]).any(dim=1)
        kept = kept | (undecided & ~blocked)


def _pair_mask(labels: Tensor, valid: Tensor, rank: Tensor) -> Tensor:
    """(B, N, N): same class, both valid, i before j."""
    same = labels[:, :, None] == labels[:, None, :]
    both = valid[:, :, None] & valid[:, None, :]
    return same & both & (rank[:, :, None] < rank[:, None, :])


def circle_nms(
    boxes: Tensor,
    scores: Tensor,
    labels: Tensor,
    radius: PerClass,
    valid: Tensor | None = None,
) -> Tensor:
    """Circle NMS (see the module's rules) -> keep mask (B, N) or (N,) bool."""
    b, s, lab, ok, unbatched = _prepare(boxes, scores, labels, valid)
    keep = _circle(b, s, lab, ok, radius)
    return keep[0] if unbatched else keep


def _circle(b: Tensor, s: Tensor, lab: Tensor, ok: Tensor, radius: PerClass) -> Tensor:
    if b.shape[1] == 0:
        return ok.clone()
    r = _per_box(radius, lab, ok, b.dtype, "radius")
    rank = _rank(s, ok)
    xy = b[..., :2]
    d2 = ((xy[:, :, None, :] - xy[:, None, :, :]) ** 2).sum(-1)
    # nan >= 0 is false: a NaN radius is off, like a negative one.
    near = (d2 <= (r * r)[:, :, None]) & (r >= 0)[:, :, None]
    return _greedy(_pair_mask(lab, ok, rank) & near, ok)


def greedy_nms(
    boxes: Tensor,
    scores: Tensor,
    labels: Tensor,
    iou_threshold: PerClass,
    valid: Tensor | None = None,
    iou: str = "bev",
) -> Tensor:
    """Greedy rotated-IoU NMS, per class (suppress IoU > threshold) -> keep (B, N) or (N,)."""
    b, s, lab, ok, unbatched = _prepare(boxes, scores, labels, valid)
    if b.shape[1] == 0:
        return ok[0] if unbatched else ok
    thr = _per_box(iou_threshold, lab, ok, b.dtype, "iou_threshold")
    rank = _rank(s, ok)
    pairs = _pair_mask(lab, ok, rank)
    overlap = _iou_fn(iou)(b, b, candidates=pairs | pairs.transpose(1, 2))
    keep = _greedy(pairs & (overlap > thr[:, :, None]), ok)
    return keep[0] if unbatched else keep


def _iou_fn(iou: str):
    if iou == "bev":
        return iou_bev
    if iou == "3d":
        return iou_3d
    raise ValueError(f"iou must be 'bev' or '3d', got {iou!r}")


def soft_nms(
    boxes: Tensor,
    scores: Tensor,
    labels: Tensor,
    sigma: PerClass = 0.5,
    score_threshold: PerClass = 0.0,
    valid: Tensor | None = None,
    iou: str = "bev",
) -> NMSResult:
    """Gaussian Soft-NMS, per class (see the module's rules)."""
    b, s, lab, ok, unbatched = _prepare(boxes, scores, labels, valid)
    result = _soft(b, s, lab, ok, sigma, score_threshold, iou)
    return _unbatch(result, unbatched)


def _soft(
    b: Tensor, s: Tensor, lab: Tensor, ok: Tensor, sigma: PerClass, thr: PerClass, iou: str
) -> NMSResult:
    cur = s.clone()
    if b.shape[1] == 0:
        return NMSResult(ok.clone(), cur)
    sig = _per_box(sigma, lab, ok, s.dtype, "sigma")
    if bool((sig[ok] <= 0).any()):
        raise ValueError("sigma must be > 0")
    t = _per_box(thr, lab, ok, s.dtype, "score_threshold")
    above = ok & (s >= t)
    same = (lab[:, :, None] == lab[:, None, :]) & above[:, :, None] & above[:, None, :]
    overlap = _iou_fn(iou)(b, b, candidates=same).to(s.dtype)
    n = b.shape[1]
    index = torch.arange(n, device=b.device)
    earlier = index[:, None] < index[None, :]  # (N, N): i wins a tie with j
    adjacent = (overlap > 0) & (index[:, None] != index[None, :])  # (B, N, N), symmetric
    factor = torch.exp(-(overlap**2) / sig[:, :, None])  # decay of j when i is selected
    selected = torch.zeros_like(ok)
    while True:
        cand = ~selected & ok & (cur >= t)
        if not bool(cand.any()):
            break
        ci, cj = cur[:, :, None], cur[:, None, :]
        beats = (ci > cj) | ((ci == cj) & earlier)  # [b, i, j]: i comes before j
        beaten = (adjacent & cand[:, :, None] & beats).any(dim=1)
        pick = cand & ~beaten  # local maxima: no overlapping candidate comes before them
        selected = selected | pick
        one = torch.ones((), dtype=factor.dtype, device=factor.device)
        decay = torch.where(pick[:, :, None] & adjacent, factor, one).prod(dim=1)
        cur = torch.where(selected, cur, cur * decay)
    return NMSResult(selected & (cur >= t), cur)


def _unbatch(result: NMSResult, unbatched: bool) -> NMSResult:
    return NMSResult(result.keep[0], result.scores[0]) if unbatched else result


def hierarchical_nms(
    boxes: Tensor,
    scores: Tensor,
    labels: Tensor,
    radius: PerClass,
    sigma: PerClass = 0.5,
    score_threshold: PerClass = 0.1,
    valid: Tensor | None = None,
    iou: str = "bev",
    pre_max_size: int | None = None,
    post_max_size: int | None = None,
) -> NMSResult:
    """CNMSMM's hierarchical NMS: Circle NMS (``radius``, m), Gaussian Soft-NMS (``sigma``) on
    its survivors, then the score threshold; per class (see the module's rules)."""
    b, s, lab, ok, unbatched = _prepare(boxes, scores, labels, valid)
    t = _per_box(score_threshold, lab, ok, s.dtype, "score_threshold")
    ok = ok & (s >= t)
    if pre_max_size is not None:
        ok = ok & (_rank(s, ok) < pre_max_size)
    alive = _circle(b, s, lab, ok, radius)
    result = _soft(b, s, lab, alive, sigma, score_threshold, iou)
    keep = result.keep
    if post_max_size is not None:
        keep = keep & (_rank(result.scores, keep) < post_max_size)
    return _unbatch(NMSResult(keep, result.scores), unbatched)
