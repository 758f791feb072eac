"""CNMSMM's composite loss: CIoU for rotated 3D / BEV boxes and Quality Focal Loss for scores.

Both return per-element losses reduced as detection codebases do it (:func:`weight_reduce_loss`:
optional per-element ``weight``, ``reduction`` ``"none" | "mean" | "sum"``, ``avg_factor``),
and are differentiable: CIoU's gradient runs through the exact rotated overlap
(:mod:`easypoly.detect.geometry`).

**CIoU** (Zheng et al. 2020) of a predicted box p and its target g::

    loss = 1 - IoU + rho^2 / c^2 + alpha * v,     alpha = v / (1 - IoU + v)

- ``IoU``: rotated 3D IoU (``mode="3d"``) or rotated BEV IoU (``mode="bev"``);
- ``rho``: distance between the centres (3D, or in the ground plane for ``"bev"``);
- ``c``: diagonal of the smallest box enclosing both boxes' corners whose axes are those of the
  target's heading frame (and z). It is the usual enclosing box when the boxes are axis-aligned
  (yaw 0 or pi / 2), and it turns with the pair, so the loss is invariant under a rigid motion
  shared by both boxes (a world-aligned box would not be);
- ``v``, the aspect consistency: ``(4 / pi^2) (atan(l_g / w_g) - atan(l_p / w_p))^2`` in BEV
  (``l / w`` is the image boxes' ``width / height`` of the 2D CIoU when yaw = 0); in 3D the mean
  of that term and the same term on ``l / h`` (the side profile), so ``v`` stays in [0, 1];
- ``alpha`` is a weight, not differentiated (as in the CIoU paper's code, mmdetection and
  torchvision); ``detach_alpha=False`` differentiates it too.

The heading enters only through the overlap, which is the same for yaw and yaw + pi: pair it
with a direction classifier or a sine-cosine heading loss, as rotated-box detectors do.

**Quality Focal Loss** (Li et al. 2020, Generalized Focal Loss): for logits x, sigma(x) and a
soft target y in [0, 1] (the IoU quality of a positive's box at its class, 0 elsewhere)::

    QFL = -|y - sigma(x)|^beta * ((1 - y) log(1 - sigma(x)) + y log(sigma(x)))

computed from the logits (numerically stable binary cross-entropy with logits).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from easypoly.detect.geometry import bev_overlap, corners_3d

__all__ = [
    "CIoULoss",
    "QualityFocalLoss",
    "ciou_loss",
    "quality_focal_loss",
    "weight_reduce_loss",
]

_REDUCTIONS = ("none", "mean", "sum")


def weight_reduce_loss(
    loss: Tensor,
    weight: Tensor | None = None,
    reduction: str = "mean",
    avg_factor: float | Tensor | None = None,
) -> Tensor:
    """Weight (broadcast to ``loss``'s shape) and reduce a per-element loss.

    ``avg_factor`` (mmdetection's): with ``"mean"`` the weighted sum is divided by it (e.g. the
    number of positives) instead of the element count; with ``"none"`` it is ignored; with
    ``"sum"`` it is an error. The mean of no elements is 0 (with a gradient graph), not NaN.
    """
    if reduction not in _REDUCTIONS:
        raise ValueError(f"reduction must be one of {_REDUCTIONS}, got {reduction!r}")
    if weight is not None:
        weight = weight.to(loss.dtype)
        if weight.dim() < loss.dim() and weight.shape == loss.shape[: weight.dim()]:
            weight = weight.reshape(*weight.shape, *([1] * (loss.dim() - weight.dim())))
        loss = loss * weight
    if reduction == "none":
        return loss
    if reduction == "sum":
        if avg_factor is not None:
            raise ValueError('avg_factor cannot be used with reduction="sum"')
        return loss.sum()
    if avg_factor is None:
        return loss.sum() * 0.0 if loss.numel() == 0 else loss.mean()
    eps = torch.finfo(loss.dtype).eps
    return loss.sum() / (torch.as_tensor(avg_factor, dtype=loss.dtype, device=loss.device) + eps)


def _enclosing_diagonal2(pred: Tensor, target: Tensor, mode: str) -> Tensor:
    """Squared diagonal of the box enclosing both boxes, in the target's heading frame."""
    c, s = torch.cos(target[..., 6:7]), torch.sin(target[..., 6:7])  # (..., 1)
    pts = torch.cat([corners_3d(pred), corners_3d(target)], dim=-2)  # (..., 16, 3)
    rel = pts[..., :2] - target[..., None, :2]
    u = c * rel[..., 0] + s * rel[..., 1]
    w = -s * rel[..., 0] + c * rel[..., 1]
    d2 = (u.amax(-1) - u.amin(-1)) ** 2 + (w.amax(-1) - w.amin(-1)) ** 2
    if mode == "3d":
        z = pts[..., 2]
        d2 = d2 + (z.amax(-1) - z.amin(-1)) ** 2
    return d2


def _aspect(pred: Tensor, target: Tensor, mode: str) -> Tensor:
    k = 4.0 / math.pi**2
    bev = torch.atan(target[..., 4] / target[..., 3]) - torch.atan(pred[..., 4] / pred[..., 3])
    v = k * bev * bev
    if mode == "3d":
        side = torch.atan(target[..., 4] / target[..., 5]) - torch.atan(pred[..., 4] / pred[..., 5])
        v = 0.5 * (v + k * side * side)
    return v


def ciou_loss(
    pred: Tensor,
    target: Tensor,
    weight: Tensor | None = None,
    reduction: str = "mean",
    avg_factor: float | Tensor | None = None,
    mode: str = "3d",
    eps: float = 1e-7,
    detach_alpha: bool = True,
) -> Tensor:
    """CIoU loss of (..., 7+) predicted and target boxes, element by element (see the module).

    Sizes must be positive (a head that regresses log-sizes exponentiates them first).

    ``eps`` guards the IoU's union, the enclosing diagonal and alpha's denominator (``1e-7``, as
    torchvision's ``complete_box_iou_loss``). ``weight``: per box, broadcast to (...).
    """
    if mode not in ("3d", "bev"):
        raise ValueError(f"mode must be '3d' or 'bev', got {mode!r}")
    if pred.shape[-1] < 7 or target.shape[-1] < 7:
        raise ValueError("pred and target must have >= 7 columns (x, y, z, w, l, h, yaw)")
    pred, target = torch.broadcast_tensors(pred[..., :7], target[..., :7])
    inter = bev_overlap(pred, target)
    area_p = pred[..., 3] * pred[..., 4]
    area_t = target[..., 3] * target[..., 4]
    if mode == "3d":
        lo = torch.maximum(pred[..., 2] - 0.5 * pred[..., 5], target[..., 2] - 0.5 * target[..., 5])
        hi = torch.minimum(pred[..., 2] + 0.5 * pred[..., 5], target[..., 2] + 0.5 * target[..., 5])
        inter = inter * (hi - lo).clamp(min=0.0)
        area_p = area_p * pred[..., 5]
        area_t = area_t * target[..., 5]
    iou = inter / (area_p + area_t - inter + eps)
    dims = 3 if mode == "3d" else 2
    rho2 = ((pred[..., :dims] - target[..., :dims]) ** 2).sum(-1)
    c2 = _enclosing_diagonal2(pred, target, mode)
    v = _aspect(pred, target, mode)
    if detach_alpha:
        with torch.no_grad():
            alpha = v / (1.0 - iou + v + eps)
    else:
        alpha = v / (1.0 - iou + v + eps)
    loss = 1.0 - iou + rho2 / (c2 + eps) + alpha * v
    return weight_reduce_loss(loss, weight, reduction, avg_factor)


def quality_focal_loss(
    pred: Tensor,
    target: Tensor | tuple[Tensor, Tensor],
    weight: Tensor | None = None,
    reduction: str = "mean",
    avg_factor: float | Tensor | None = None,
    beta: float = 2.0,
) -> Tensor:
    """Quality Focal Loss of (N, C) logits (see the module).

    ``target``: either (N, C) soft targets in [0, 1], or ``(labels, quality)`` with (N,) class
    ids (a label outside ``0..C-1``, e.g. ``C`` or ``-1``, is background: target 0 for every
    class) and (N,) IoU qualities of the positives (as mmdetection's ``QualityFocalLoss``).
    Per-element loss (N, C) is summed over the classes, giving (N,) (``reduction="none"``);
    ``weight``: (N,) per box or (N, C) per element.
    """
    if pred.dim() != 2:
        raise ValueError(f"pred must be (N, C) logits, got {tuple(pred.shape)}")
    if isinstance(target, tuple):
        labels, quality = target
        soft = torch.zeros_like(pred)
        pos = (labels >= 0) & (labels < pred.shape[1])
        rows = torch.nonzero(pos, as_tuple=True)[0]
        soft[rows, labels[rows]] = quality[rows].to(pred.dtype)
    else:
        soft = target.to(pred.dtype)
        if soft.shape != pred.shape:
            raise ValueError(f"target {tuple(soft.shape)} must match pred {tuple(pred.shape)}")
    soft = soft.detach()
    prob = torch.sigmoid(pred)
    loss = F.binary_cross_entropy_with_logits(pred, soft, reduction="none")
    loss = loss * (soft - prob).abs().pow(beta)
    if weight is not None and weight.shape == loss.shape:
        loss, weight = loss * weight.to(loss.dtype), None
    return weight_reduce_loss(loss.sum(dim=1), weight, reduction, avg_factor)


class CIoULoss(nn.Module):
    """:func:`ciou_loss` as a module, scaled by ``loss_weight`` (mmdetection style)."""

    def __init__(
        self,
        mode: str = "3d",
        reduction: str = "mean",
        loss_weight: float = 1.0,
        eps: float = 1e-7,
        detach_alpha: bool = True,
    ) -> None:
        super().__init__()
        self.mode, self.reduction, self.loss_weight = mode, reduction, loss_weight
        self.eps, self.detach_alpha = eps, detach_alpha

    def forward(
        self,
        pred: Tensor,
        target: Tensor,
        weight: Tensor | None = None,
        avg_factor: float | Tensor | None = None,
        reduction_override: str | None = None,
    ) -> Tensor:
        reduction = reduction_override or self.reduction
        return self.loss_weight * ciou_loss(
            pred, target, weight, reduction, avg_factor, self.mode, self.eps, self.detach_alpha
        )


class QualityFocalLoss(nn.Module):
    """:func:`quality_focal_loss` as a module, scaled by ``loss_weight``."""

    def __init__(self, beta: float = 2.0, reduction: str = "mean", loss_weight: float = 1.0):
        super().__init__()
        self.beta, self.reduction, self.loss_weight = beta, reduction, loss_weight

    def forward(
        self,
        pred: Tensor,
        target: Tensor | tuple[Tensor, Tensor],
        weight: Tensor | None = None,
        avg_factor: float | Tensor | None = None,
        reduction_override: str | None = None,
    ) -> Tensor:
        reduction = reduction_override or self.reduction
        return self.loss_weight * quality_focal_loss(
            pred, target, weight, reduction, avg_factor, self.beta
        )
