"""A small CenterPoint-style BEV detector and its CNMSMM training loss (a demonstration).

- :func:`rasterize`: points (P, 3) -> a (3, G, G) bird's-eye-view grid of ``VOXEL`` m cells
  over ``[-RANGE, RANGE)^2`` m (ego frame): log(1 + points above the ground), their top
  height / 4 m, log(1 + ground points);
- :class:`BEVNet`: a few 3x3 convolutions, one stride-2 stage, then two heads on the
  (G / 2, G / 2) map of ``CELL`` m cells: ``heat`` (B, C, H, W) class logits, ``reg``
  (B, 8, H, W): ``dx, dy`` (m from the cell centre), ``z`` (m), ``log w, log l, log h``
  (log m), ``sin yaw, cos yaw``;
- :func:`detection_loss`: every cell within ``POSITIVE_RADIUS`` of a ground-truth centre
  regresses that box (rotated 3D CIoU + an L1 heading term, as CIoU is blind to yaw + pi), and
  the class logits learn the Quality Focal Loss with the decoded box's BEV IoU as the target
  of its cell's class (0 elsewhere), so scores rank boxes by localisation quality.

Each object gets several positive cells, so the raw output has many overlapping candidates
per object: the input NMS is for.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from easypoly.detect import ciou_loss, iou_bev_aligned, quality_focal_loss

RANGE = 40.0  # m, half side of the square grid
VOXEL = 0.5  # m, input cell
STRIDE = 2
CELL = VOXEL * STRIDE  # m, output cell
GRID = int(2 * RANGE / VOXEL)
GROUND = 0.25  # m, points below this height are ground
#: Per class, m: cells whose centre is at most this far from a box centre are its positives.
POSITIVE_RADIUS = (1.2, 0.8)
#: Per class: QFL weight of a positive cell's own-class term. QFL's gradient on a positive
#: grows with (quality - score) cubed, and a small box's BEV IoU quality starts near 0, so
#: without a boost the pedestrian logits barely leave their prior within a few CPU minutes.
POSITIVE_WEIGHT = (1.0, 8.0)


def rasterize(points: Tensor) -> Tensor:
    """(P, 3+) ego-frame points (m) -> (3, GRID, GRID) features; map[:, i, j] is the cell at
    x index i, y index j."""
    ij = torch.floor((points[:, :2] + RANGE) / VOXEL).long()
    inside = ((ij >= 0) & (ij < GRID)).all(1)
    flat = ij[inside, 0] * GRID + ij[inside, 1]
    z = points[inside, 2].float()
    above = z > GROUND
    grid = torch.zeros(3, GRID * GRID)
    grid[0].index_add_(0, flat[above], torch.ones(int(above.sum())))
    grid[1].scatter_reduce_(0, flat[above], z[above].clamp(0.0, 4.0) / 4.0, "amax")
    grid[2].index_add_(0, flat[~above], torch.ones(int((~above).sum())))
    grid[0], grid[2] = torch.log1p(grid[0]), torch.log1p(grid[2])
    return grid.view(3, GRID, GRID)


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
    )


class BEVNet(nn.Module):
    """(B, 3, GRID, GRID) grids -> ``heat`` (B, classes, GRID / 2, GRID / 2) logits and ``reg``
    (B, 8, GRID / 2, GRID / 2) (see the module)."""

    def __init__(self, classes: int = 2, width: int = 24) -> None:
        super().__init__()
        self.backbone = nn.Sequential(
            _block(3, width // 2),
            _block(width // 2, width, STRIDE),
            _block(width, width),
            _block(width, width),
        )
        self.heat = nn.Sequential(_block(width, width), nn.Conv2d(width, classes, 1))
        self.reg = nn.Sequential(_block(width, width), nn.Conv2d(width, 8, 1))
        nn.init.constant_(self.heat[-1].bias, -4.0)  # a low prior: almost every cell is empty

    def forward(self, grid: Tensor) -> tuple[Tensor, Tensor]:
        features = self.backbone(grid)
        return self.heat(features), self.reg(features)


def cell_centres(size: int) -> Tensor:
    """(size, size, 2) x, y (m) of the output cell centres."""
    c = -RANGE + (torch.arange(size) + 0.5) * CELL
    return torch.stack(torch.meshgrid(c, c, indexing="ij"), -1)


def decode(reg: Tensor) -> Tensor:
    """(B, 8, H, W) regression -> (B, H * W, 7) ego-frame boxes ``x, y, z, w, l, h, yaw``."""
    r = reg.permute(0, 2, 3, 1)
    xy = cell_centres(r.shape[1]).to(r) + r[..., :2]
    size = torch.exp(r[..., 3:6].clamp(-3.0, 3.0))
    yaw = torch.atan2(r[..., 6], r[..., 7])
    boxes = torch.cat([xy, r[..., 2:3], size, yaw[..., None]], -1)
    return boxes.reshape(r.shape[0], -1, 7)


def assign(boxes: Tensor, labels: Tensor, size: int) -> Tensor:
    """Positive cells of one frame: (size * size,) index into ``boxes`` (M, 7) of the nearest
    box whose centre is within its class's :data:`POSITIVE_RADIUS`, else -1."""
    if len(boxes) == 0:
        return torch.full((size * size,), -1, dtype=torch.long)
    d = torch.cdist(cell_centres(size).reshape(-1, 2), boxes[:, :2].float())
    radius = torch.tensor(POSITIVE_RADIUS)[labels]
    d = torch.where(d <= radius, d, torch.inf)
    best, index = d.min(1)
    return torch.where(torch.isfinite(best), index, -1)


def detection_loss(
    heat: Tensor, reg: Tensor, boxes: list[Tensor], labels: list[Tensor]
) -> dict[str, Tensor]:
    """QFL + CIoU + heading loss of a batch; ``boxes[b]`` (M_b, 7) and ``labels[b]`` (M_b,)
    the ground truth of frame b. Returns ``total``, ``qfl``, ``ciou``, ``heading``."""
    b, classes, h, w = heat.shape
    pred = decode(reg)
    logits = heat.permute(0, 2, 3, 1).reshape(b * h * w, classes)
    target_boxes, target_labels, rows = [], [], []
    for k in range(b):
        index = assign(boxes[k], labels[k], h)
        pos = torch.nonzero(index >= 0).squeeze(1)
        rows.append(k * h * w + pos)
        target_boxes.append(boxes[k][index[pos]].float())
        target_labels.append(labels[k][index[pos]])
    rows = torch.cat(rows)
    gt = torch.cat(target_boxes)
    cls = torch.full((b * h * w,), classes, dtype=torch.long)
    cls[rows] = torch.cat(target_labels)
    box = pred.reshape(-1, 7)[rows]
    quality = torch.zeros(b * h * w)
    quality[rows] = iou_bev_aligned(box.detach(), gt).clamp(0.0, 1.0)
    weight = torch.ones_like(logits)
    weight[rows, cls[rows]] = torch.tensor(POSITIVE_WEIGHT)[cls[rows]]
    n = max(len(rows), 1)
    qfl = quality_focal_loss(logits, (cls, quality), weight, avg_factor=n)
    if len(rows):
        ciou = ciou_loss(box, gt, mode="3d")
        yaw_pred = reg.permute(0, 2, 3, 1).reshape(-1, 8)[rows, 6:8]
        heading = (yaw_pred - torch.stack([gt[:, 6].sin(), gt[:, 6].cos()], 1)).abs().mean()
    else:
        ciou = heading = pred.sum() * 0.0
    return {"total": qfl + 2.0 * ciou + heading, "qfl": qfl, "ciou": ciou, "heading": heading}
