"""Multi-modal augmentation: flips, rotation, rescale, translation, ground-truth sampling.

Every transform is applied consistently to the points, the boxes and the camera projection.

A :class:`LidarSample` carries the points, the boxes and the projection of the *original*
LiDAR frame into its camera images, and records every global transform as one 4 x 4 matrix
``transform`` (original LiDAR frame -> augmented frame, ``p_aug = T p``). Images are not
warped: to fuse image features, points are mapped back by ``T^-1`` before projecting
(:meth:`LidarSample.image_projection`, or ``transform=`` in
:func:`easypoly.detect.projection.project_points`), so they land where they were seen.

Global transforms are similarities of the ground plane times the same scale on z: flips,
rotations about z, uniform scales and translations. On boxes ``x, y, z, w, l, h, yaw[, vx,
vy]``: the centre moves with the points, sizes scale, the heading vector ``(cos yaw, sin yaw)``
and the velocity turn (and mirror) with the plane, velocities scale with the factor (they are
displacements per second); yaws are wrapped to [-pi, pi).

- ``flip(s, "x")``: mirror in the x-z plane (y -> -y, yaw -> -yaw, vy -> -vy);
- ``flip(s, "y")``: mirror in the y-z plane (x -> -x, yaw -> pi - yaw, vx -> -vx);
- ``flip(s, "xy")``: the double flip, both mirrors, which is the rotation by pi about z.

Ground-truth sampling pastes objects (their box and the points inside it) from a
:class:`GTDatabase` at their stored positions, as SECOND / CenterPoint do, after a collision
check against the sample's boxes and the objects already pasted (rotated BEV overlap); scene
points inside a pasted box are removed. Pasted points are flagged (``pasted_points``): they
have no image evidence, so a fusion model can mask their image features.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from easypoly.detect.geometry import _pairwise, bev_overlap, points_in_boxes

__all__ = [
    "GTDatabase",
    "GlobalAugmentation",
    "LidarSample",
    "double_flip_views",
    "flip",
    "flip_matrix",
    "rotate",
    "rotation_matrix",
    "sample_ground_truth",
    "scale",
    "scale_matrix",
    "transform_boxes",
    "transform_sample",
    "translate",
    "translation_matrix",
]


def _wrap(angle: Tensor) -> Tensor:
    return torch.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class LidarSample:
    """One training sample.

    - ``points`` (N, 3+F): x, y, z (m) in the current (augmented) frame, then F features
      (intensity, time, ...) that augmentation carries unchanged;
    - ``boxes`` (M, 7) or (M, 9): x, y, z, w, l, h, yaw[, vx, vy] in the current frame;
    - ``labels`` (M,) class ids, or None;
    - ``lidar_to_image`` (3, 4) or (K, 3, 4): projection of the *original* LiDAR frame into
      the K camera images (:mod:`easypoly.detect.projection`), or None;
    - ``transform`` (4, 4): original frame -> current frame (identity when None is given);
    - ``pasted_points`` (N,), ``pasted_boxes`` (M,) bool: added by ground-truth sampling.
    """

    points: Tensor
    boxes: Tensor
    labels: Tensor | None = None
    lidar_to_image: Tensor | None = None
    transform: Tensor | None = None
    pasted_points: Tensor | None = None
    pasted_boxes: Tensor | None = None

    def __post_init__(self) -> None:
        p, b = self.points, self.boxes
        if p.dim() != 2 or p.shape[1] < 3:
            raise ValueError(f"points must be (N, 3+), got {tuple(p.shape)}")
        if b.dim() != 2 or b.shape[1] not in (7, 9):
            raise ValueError(f"boxes must be (M, 7) or (M, 9), got {tuple(b.shape)}")
        if self.labels is not None and self.labels.shape != b.shape[:1]:
            raise ValueError(f"labels {tuple(self.labels.shape)} must be ({b.shape[0]},)")
        if self.transform is None:
            eye = torch.eye(4, dtype=p.dtype, device=p.device)
            object.__setattr__(self, "transform", eye)
        elif self.transform.shape != (4, 4):
            raise ValueError(f"transform must be (4, 4), got {tuple(self.transform.shape)}")
        if self.pasted_points is None:
            object.__setattr__(self, "pasted_points", torch.zeros_like(p[:, 0], dtype=torch.bool))
        if self.pasted_boxes is None:
            object.__setattr__(self, "pasted_boxes", torch.zeros_like(b[:, 0], dtype=torch.bool))
        if self.pasted_points.shape != p.shape[:1] or self.pasted_boxes.shape != b.shape[:1]:
            raise ValueError("pasted_points / pasted_boxes must have one flag per point / box")

    @property
    def inverse_transform(self) -> Tensor:
        """(4, 4) current frame -> original LiDAR frame."""
        return torch.linalg.inv(self.transform)

    def image_projection(self) -> Tensor:
        """(3, 4) or (K, 3, 4) projection of the *current* frame into the original images."""
        if self.lidar_to_image is None:
            raise ValueError("this sample has no lidar_to_image projection")
        return self.lidar_to_image.to(self.transform.dtype) @ self.inverse_transform


def _check_similarity(matrix: Tensor) -> float:
    """Scale factor of a ground-plane similarity x uniform scale; raises for other matrices."""
    m = matrix.detach().to(device="cpu", dtype=torch.float64)
    a = m[:2, :2]
    s2 = float(torch.det(a).abs())
    scale_ = math.sqrt(s2)
    tol = 1e-6 * max(1.0, s2)
    ok = (
        s2 > 0
        and torch.allclose(a.T @ a, torch.eye(2, dtype=m.dtype) * s2, atol=tol)
        and torch.allclose(m[:2, 2], torch.zeros(2, dtype=m.dtype), atol=tol)
        and torch.allclose(m[2, :2], torch.zeros(2, dtype=m.dtype), atol=tol)
        and abs(float(m[2, 2]) - scale_) <= tol
        and torch.allclose(m[3], torch.tensor([0.0, 0, 0, 1], dtype=m.dtype))
    )
    if not ok:
        raise ValueError(
            "transform must be a ground-plane rotation/reflection times a uniform scale, "
            "plus a translation"
        )
    return scale_


def transform_boxes(boxes: Tensor, matrix: Tensor) -> Tensor:
    """(M, 7 or 9) boxes through a (4, 4) similarity (see the module) -> (M, 7 or 9)."""
    s = _check_similarity(matrix)
    m = matrix.to(boxes.dtype)
    a2 = m[:2, :2]
    out = boxes.clone()
    out[:, :3] = boxes[:, :3] @ m[:3, :3].T + m[:3, 3]
    out[:, 3:6] = boxes[:, 3:6] * s
    heading = torch.stack([torch.cos(boxes[:, 6]), torch.sin(boxes[:, 6])], dim=1) @ a2.T
    out[:, 6] = _wrap(torch.atan2(heading[:, 1], heading[:, 0]))
    if boxes.shape[1] >= 9:
        out[:, 7:9] = boxes[:, 7:9] @ a2.T
    return out


def transform_sample(sample: LidarSample, matrix: Tensor) -> LidarSample:
    """Apply a (4, 4) similarity to the points and boxes; record it in ``transform``."""
    m = matrix.to(dtype=sample.points.dtype, device=sample.points.device)
    points = sample.points.clone()
    points[:, :3] = sample.points[:, :3] @ m[:3, :3].T + m[:3, 3]
    boxes = transform_boxes(sample.boxes, m)
    total = m.to(sample.transform.dtype) @ sample.transform
    return replace(sample, points=points, boxes=boxes, transform=total)


def _matrix(linear: list[list[float]], offset=(0.0, 0.0, 0.0)) -> Tensor:
    out = torch.eye(4, dtype=torch.float64)
    out[:3, :3] = torch.tensor(linear, dtype=torch.float64)
    out[:3, 3] = torch.tensor(offset, dtype=torch.float64)
    return out


def flip_matrix(axis: str) -> Tensor:
    """(4, 4) mirror: ``"x"`` y -> -y, ``"y"`` x -> -x, ``"xy"`` both (rotation by pi)."""
    signs = {"x": (1.0, -1.0), "y": (-1.0, 1.0), "xy": (-1.0, -1.0)}
    if axis not in signs:
        raise ValueError(f"axis must be 'x', 'y' or 'xy', got {axis!r}")
    sx, sy = signs[axis]
    return _matrix([[sx, 0, 0], [0, sy, 0], [0, 0, 1]])


def rotation_matrix(angle: float) -> Tensor:
    """(4, 4) rotation by ``angle`` (rad) about +z (counter-clockwise seen from above)."""
    c, s = math.cos(angle), math.sin(angle)
    return _matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def scale_matrix(factor: float) -> Tensor:
    if not factor > 0:
        raise ValueError(f"scale factor must be > 0, got {factor}")
    return _matrix([[factor, 0, 0], [0, factor, 0], [0, 0, factor]])


def translation_matrix(offset) -> Tensor:
    return _matrix([[1, 0, 0], [0, 1, 0], [0, 0, 1]], tuple(float(v) for v in offset))


def flip(sample: LidarSample, axis: str) -> LidarSample:
    """Mirror the sample (``"x"``, ``"y"`` or the double flip ``"xy"``; see the module)."""
    return transform_sample(sample, flip_matrix(axis))


def rotate(sample: LidarSample, angle: float) -> LidarSample:
    """Rotate the sample by ``angle`` (rad) about the LiDAR's z axis."""
    return transform_sample(sample, rotation_matrix(angle))


def scale(sample: LidarSample, factor: float) -> LidarSample:
    """Scale the sample about the LiDAR origin (points, centres, sizes, velocities)."""
    return transform_sample(sample, scale_matrix(factor))


def translate(sample: LidarSample, offset) -> LidarSample:
    """Translate the sample by a (3,) offset (m)."""
    return transform_sample(sample, translation_matrix(offset))


def double_flip_views(sample: LidarSample) -> list[LidarSample]:
    """The four test-time views of CenterPoint's double flip: as is, flip x, flip y, both."""
    return [sample, flip(sample, "x"), flip(sample, "y"), flip(sample, "xy")]


@dataclass(frozen=True)
class GlobalAugmentation:
    """Random global transform: flips (each with its probability; both together give the
    double flip), a rotation uniform in ``rotation_range`` (rad), a scale uniform in
    ``scale_range``, a translation with normal per-axis ``translation_std`` (m), composed in
    that order into one matrix. Defaults: CenterPoint's training ranges (±pi/8, 0.95-1.05,
    0.2 m)."""

    flip_x_prob: float = 0.5
    flip_y_prob: float = 0.5
    rotation_range: tuple[float, float] = (-math.pi / 8, math.pi / 8)
    scale_range: tuple[float, float] = (0.95, 1.05)
    translation_std: tuple[float, float, float] = field(default=(0.2, 0.2, 0.2))

    def sample_matrix(self, generator: torch.Generator | None = None) -> Tensor:
        """Draw one (4, 4) float64 transform (CPU generator)."""
        u = torch.rand(4, generator=generator, dtype=torch.float64)
        n = torch.randn(3, generator=generator, dtype=torch.float64)
        m = torch.eye(4, dtype=torch.float64)
        if u[0] < self.flip_x_prob:
            m = flip_matrix("x") @ m
        if u[1] < self.flip_y_prob:
            m = flip_matrix("y") @ m
        lo, hi = self.rotation_range
        m = rotation_matrix(lo + float(u[2]) * (hi - lo)) @ m
        lo, hi = self.scale_range
        m = scale_matrix(lo + float(u[3]) * (hi - lo)) @ m
        std = torch.as_tensor(self.translation_std, dtype=torch.float64)
        return translation_matrix((n * std).tolist()) @ m

    def __call__(self, sample: LidarSample, generator: torch.Generator | None = None):
        return transform_sample(sample, self.sample_matrix(generator))


@dataclass(frozen=True)
class GTDatabase:
    """Object crops: ``boxes`` (K, 7 or 9), ``labels`` (K,), and the points inside each box,
    concatenated in ``points`` (P, 3+F) with object k's rows at ``offsets[k]:offsets[k + 1]``;
    everything in the LiDAR frame of the scene the object came from."""

    boxes: Tensor
    labels: Tensor
    points: Tensor
    offsets: Tensor

    @classmethod
    def from_scenes(cls, scenes: Iterable[tuple[Tensor, Tensor, Tensor]]) -> GTDatabase:
        """Build from ``(points (N, 3+F), boxes (M, 7 or 9), labels (M,))`` per scene: each
        object keeps the points inside its box (:func:`points_in_boxes`)."""
        boxes, labels, points, counts = [], [], [], []
        for pts, bxs, lab in scenes:
            inside = points_in_boxes(pts, bxs)  # (N, M)
            for m in range(bxs.shape[0]):
                crop = pts[inside[:, m]]
                boxes.append(bxs[m])
                labels.append(lab[m])
                points.append(crop)
                counts.append(crop.shape[0])
        if not boxes:
            raise ValueError("no objects to build a ground-truth database from")
        offsets = torch.zeros(len(counts) + 1, dtype=torch.long)
        offsets[1:] = torch.cumsum(torch.tensor(counts, dtype=torch.long), 0)
        return cls(torch.stack(boxes), torch.stack(labels), torch.cat(points), offsets)

    def __len__(self) -> int:
        return self.boxes.shape[0]

    def object_points(self, k: int) -> Tensor:
        return self.points[int(self.offsets[k]) : int(self.offsets[k + 1])]


def _collides(candidates: Tensor, others: Tensor) -> Tensor:
    """(C, M) bool: positive rotated BEV overlap, computed in float64."""
    if candidates.shape[0] == 0 or others.shape[0] == 0:
        return torch.zeros(
            candidates.shape[0], others.shape[0], dtype=torch.bool, device=candidates.device
        )
    area = _pairwise(bev_overlap, candidates[:, :7].double(), others[:, :7].double(), None)
    return area > 0


def sample_ground_truth(
    sample: LidarSample,
    database: GTDatabase,
    counts: Mapping[int, int],
    generator: torch.Generator | None = None,
    remove_points_inside: bool = True,
) -> LidarSample:
    """Paste up to ``counts[label]`` objects of each label from ``database`` into ``sample``.

    Candidates are drawn without replacement (in ascending label order, uniformly within a
    label), moved into the sample's current frame by its ``transform`` (so an object sits at
    its stored position in the original frame), and accepted in draw order when their BEV
    footprint overlaps (area > 0, float64) neither a box of the sample nor an object accepted
    before them. Scene points inside accepted boxes are removed (``remove_points_inside``);
    the accepted objects' points and boxes are appended, flagged in ``pasted_points`` /
    ``pasted_boxes``.
    """
    device = sample.points.device
    if database.points.shape[1] != sample.points.shape[1]:
        raise ValueError(
            f"database points have {database.points.shape[1]} columns, "
            f"the sample's {sample.points.shape[1]}"
        )
    if database.boxes.shape[1] != sample.boxes.shape[1]:
        raise ValueError(
            f"database boxes have {database.boxes.shape[1]} columns, "
            f"the sample's {sample.boxes.shape[1]}"
        )
    if sample.labels is None:
        raise ValueError("ground-truth sampling needs the sample's labels")
    chosen = []
    for label in sorted(counts):
        pool = torch.nonzero(database.labels.cpu() == label, as_tuple=True)[0]
        n = min(int(counts[label]), pool.shape[0])
        if n > 0:
            chosen.append(pool[torch.randperm(pool.shape[0], generator=generator)[:n]])
    if not chosen:
        return sample
    idx = torch.cat(chosen)
    cand = database.boxes[idx].to(device=device, dtype=sample.boxes.dtype)
    cand = transform_boxes(cand, sample.transform)
    hit_existing = _collides(cand, sample.boxes).any(dim=1)
    hit_each = _collides(cand, cand)
    accepted: list[int] = []
    for c in range(cand.shape[0]):
        if not bool(hit_existing[c]) and not any(bool(hit_each[c, a]) for a in accepted):
            accepted.append(c)
    if not accepted:
        return sample
    acc = torch.tensor(accepted, dtype=torch.long, device=device)
    new_boxes = cand[acc]
    m = sample.transform.to(sample.points.dtype)
    new_points = []
    for c in accepted:
        pts = database.object_points(int(idx[c])).to(device=device, dtype=sample.points.dtype)
        pts = pts.clone()
        pts[:, :3] = pts[:, :3] @ m[:3, :3].T + m[:3, 3]
        new_points.append(pts)
    pasted = torch.cat(new_points) if new_points else sample.points[:0]
    keep = torch.ones(sample.points.shape[0], dtype=torch.bool, device=device)
    if remove_points_inside and sample.points.shape[0]:
        keep = ~points_in_boxes(sample.points, new_boxes).any(dim=1)
    labels = database.labels[idx[acc.cpu()]].to(device=device, dtype=sample.labels.dtype)
    return replace(
        sample,
        points=torch.cat([sample.points[keep], pasted]),
        boxes=torch.cat([sample.boxes, new_boxes]),
        labels=torch.cat([sample.labels, labels]),
        pasted_points=torch.cat(
            [
                sample.pasted_points[keep],
                torch.ones(pasted.shape[0], dtype=torch.bool, device=device),
            ]
        ),
        pasted_boxes=torch.cat(
            [sample.pasted_boxes, torch.ones(len(accepted), dtype=torch.bool, device=device)]
        ),
    )
