"""CIoU (rotated 3D / BEV) and Quality Focal Loss: special cases against the textbook formulas
(and torchvision's ``complete_box_iou_loss`` where it imports), gradients (gradcheck in
float64, torchvision-style detached alpha), rigid-motion invariance, reductions and weights."""

import math

import numpy as np
import pytest

torch = pytest.importorskip(
    "torch", reason="easypoly.detect needs torch (the 'detect' extra): pip install -e '.[detect]'"
)

from detect_reference import ciou_2d, ciou_3d_axis_aligned, qfl  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from easypoly.detect import (  # noqa: E402
    CIoULoss,
    QualityFocalLoss,
    bev_overlap,
    ciou_loss,
    iou_bev_aligned,
    quality_focal_loss,
    weight_reduce_loss,
)


def pairs(n, seed, yaw=True, spread=1.5):
    """Predicted / target box7 pairs, mostly overlapping, some apart."""
    rng = np.random.default_rng(seed)
    t = np.empty((n, 7))
    t[:, :2] = rng.uniform(-5, 5, (n, 2))
    t[:, 2] = rng.uniform(-1, 1, n)
    t[:, 3:6] = rng.uniform(0.5, 4.0, (n, 3))
    t[:, 6] = rng.uniform(-np.pi, np.pi, n) if yaw else 0.0
    p = t.copy()
    p[:, :3] += rng.normal(0, spread, (n, 3))
    p[:, 3:6] *= rng.uniform(0.6, 1.5, (n, 3))
    if yaw:
        p[:, 6] += rng.normal(0, 0.4, n)
    return torch.tensor(p), torch.tensor(t)


def xyxy_to_box7(xyxy, z=0.0, h=1.0):
    """Differentiable (N, 4) x1 y1 x2 y2 -> yaw-0 box7 (l along x, w along y)."""
    x = (xyxy[:, 0] + xyxy[:, 2]) / 2
    y = (xyxy[:, 1] + xyxy[:, 3]) / 2
    length, width = xyxy[:, 2] - xyxy[:, 0], xyxy[:, 3] - xyxy[:, 1]
    zeros = torch.zeros_like(x)
    return torch.stack([x, y, zeros + z, width, length, zeros + h, zeros], dim=1)


def box7_to_xyxy(b):
    return torch.stack(
        [
            b[:, 0] - b[:, 4] / 2,
            b[:, 1] - b[:, 3] / 2,
            b[:, 0] + b[:, 4] / 2,
            b[:, 1] + b[:, 3] / 2,
        ],
        dim=1,
    )


def ciou_2d_torch(p, g, eps=1e-7):
    """The textbook formula on (N, 4) xyxy tensors, alpha detached (for gradients)."""
    ix = (torch.minimum(p[:, 2], g[:, 2]) - torch.maximum(p[:, 0], g[:, 0])).clamp(min=0)
    iy = (torch.minimum(p[:, 3], g[:, 3]) - torch.maximum(p[:, 1], g[:, 1])).clamp(min=0)
    wp, hp, wg, hg = p[:, 2] - p[:, 0], p[:, 3] - p[:, 1], g[:, 2] - g[:, 0], g[:, 3] - g[:, 1]
    inter = ix * iy
    iou = inter / (wp * hp + wg * hg - inter + eps)
    cw = torch.maximum(p[:, 2], g[:, 2]) - torch.minimum(p[:, 0], g[:, 0])
    ch = torch.maximum(p[:, 3], g[:, 3]) - torch.minimum(p[:, 1], g[:, 1])
    rho2 = (
        (p[:, 0] + p[:, 2] - g[:, 0] - g[:, 2]) ** 2 + (p[:, 1] + p[:, 3] - g[:, 1] - g[:, 3]) ** 2
    ) / 4
    v = 4 / math.pi**2 * (torch.atan(wg / hg) - torch.atan(wp / hp)) ** 2
    with torch.no_grad():
        alpha = v / (1 - iou + v + eps)
    return 1 - iou + rho2 / (cw**2 + ch**2 + eps) + alpha * v


def test_bev_ciou_of_axis_aligned_boxes_is_the_2d_ciou():
    p, t = pairs(300, 0, yaw=False)
    got = ciou_loss(p, t, reduction="none", mode="bev").numpy()
    pp, tt = box7_to_xyxy(p).tolist(), box7_to_xyxy(t).tolist()
    want = [ciou_2d(a, b) for a, b in zip(pp, tt, strict=True)]
    np.testing.assert_allclose(got, want, atol=1e-9)
    # A quarter turn with w <-> l swapped is the same rectangle: the same loss.
    pq, tq = p.clone(), t.clone()
    pq[:, [3, 4]], tq[:, [3, 4]] = p[:, [4, 3]], t[:, [4, 3]]
    pq[:, 6], tq[:, 6] = math.pi / 2, math.pi / 2
    np.testing.assert_allclose(ciou_loss(pq, tq, reduction="none", mode="bev"), want, atol=1e-9)


def test_3d_ciou_of_axis_aligned_boxes_is_the_extent_formula():
    p, t = pairs(300, 1, yaw=False)
    got = ciou_loss(p, t, reduction="none", mode="3d").numpy()
    want = [ciou_3d_axis_aligned(a, b) for a, b in zip(p.tolist(), t.tolist(), strict=True)]
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_bev_ciou_gradient_equals_the_textbook_formulas_gradient():
    p, t = pairs(100, 2, yaw=False, spread=0.8)
    pp = box7_to_xyxy(p).requires_grad_()
    tt = box7_to_xyxy(t)
    ours = ciou_loss(xyxy_to_box7(pp), xyxy_to_box7(tt), reduction="sum", mode="bev")
    (g_ours,) = torch.autograd.grad(ours, pp)
    ref = ciou_2d_torch(pp, tt).sum()
    (g_ref,) = torch.autograd.grad(ref, pp)
    torch.testing.assert_close(ours, ref, atol=1e-9, rtol=0)
    torch.testing.assert_close(g_ours, g_ref, atol=1e-9, rtol=0)


def test_ciou_equals_torchvision_complete_box_iou_loss():
    try:
        from torchvision.ops import complete_box_iou_loss
    except Exception as error:  # noqa: BLE001 - import error or torchvision's operator error
        pytest.skip(f"torchvision does not import beside this torch ({type(error).__name__})")
    p, t = pairs(200, 3, yaw=False)
    pp = box7_to_xyxy(p).requires_grad_()
    tt = box7_to_xyxy(t)
    ours = ciou_loss(xyxy_to_box7(pp), xyxy_to_box7(tt), reduction="none", mode="bev")
    theirs = complete_box_iou_loss(pp, tt, reduction="none")
    torch.testing.assert_close(ours, theirs, atol=1e-9, rtol=0)
    g_ours = torch.autograd.grad(ours.sum(), pp)[0]
    g_theirs = torch.autograd.grad(theirs.sum(), pp)[0]
    torch.testing.assert_close(g_ours, g_theirs, atol=1e-9, rtol=0)
    for reduction in ("mean", "sum"):
        torch.testing.assert_close(
            ciou_loss(xyxy_to_box7(pp), xyxy_to_box7(tt), reduction=reduction, mode="bev"),
            complete_box_iou_loss(pp, tt, reduction=reduction),
        )


def test_gradcheck_through_the_rotated_overlap():
    p, t = pairs(12, 4, spread=0.6)
    p.requires_grad_()
    assert torch.autograd.gradcheck(lambda x: bev_overlap(x, t), (p,), eps=1e-6, atol=1e-6)
    assert torch.autograd.gradcheck(lambda x: iou_bev_aligned(x, t), (p,), eps=1e-6, atol=1e-6)
    for mode in ("3d", "bev"):

        def full(x, mode=mode):
            return ciou_loss(x, t, reduction="none", mode=mode, detach_alpha=False)

        assert torch.autograd.gradcheck(full, (p,), eps=1e-6, atol=1e-6)
    tt = t.clone().requires_grad_()  # gradients reach the target as well
    assert torch.autograd.gradcheck(
        lambda x, y: ciou_loss(x, y, reduction="none", detach_alpha=False),
        (p, tt),
        eps=1e-6,
        atol=1e-6,
    )


def _rigid(boxes, angle, shift):
    c, s = math.cos(angle), math.sin(angle)
    out = boxes.clone()
    out[:, 0] = c * boxes[:, 0] - s * boxes[:, 1] + shift[0]
    out[:, 1] = s * boxes[:, 0] + c * boxes[:, 1] + shift[1]
    out[:, 2] = boxes[:, 2] + shift[2]
    out[:, 6] = boxes[:, 6] + angle
    return out


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    angle=st.floats(-math.pi, math.pi),
    shift=st.tuples(*[st.floats(-100, 100)] * 3),
)
def test_ciou_is_invariant_under_a_shared_rigid_motion(seed, angle, shift):
    p, t = pairs(20, seed)
    for mode in ("3d", "bev"):
        base = ciou_loss(p, t, reduction="none", mode=mode)
        moved = ciou_loss(
            _rigid(p, angle, shift), _rigid(t, angle, shift), reduction="none", mode=mode
        )
        torch.testing.assert_close(moved, base, atol=1e-9, rtol=0)
        # The heading's direction does not matter (yaw + pi: the same box).
        flipped = t.clone()
        flipped[:, 6] += math.pi
        torch.testing.assert_close(
            ciou_loss(p, flipped, reduction="none", mode=mode), base, atol=1e-9, rtol=0
        )


def test_ciou_special_values():
    p, t = pairs(10, 5)
    same = ciou_loss(t, t, reduction="none")
    assert float(same.abs().max()) < 1e-6  # identical boxes: 0 (up to eps)
    far = t.clone()
    far[:, 0] += 100.0
    loss = ciou_loss(far, t, reduction="none", mode="bev")
    assert bool(((loss > 1.9) & (loss < 2.0)).all())  # no overlap: 1 + distance term -> 2
    assert ciou_loss(p, t).dim() == 0
    module = CIoULoss(mode="bev", loss_weight=2.0)
    torch.testing.assert_close(module(p, t), 2.0 * ciou_loss(p, t, mode="bev"))
    torch.testing.assert_close(
        module(p, t, reduction_override="sum"), 2.0 * ciou_loss(p, t, mode="bev", reduction="sum")
    )
    w = torch.rand(10, dtype=torch.float64)
    torch.testing.assert_close(
        ciou_loss(p, t, weight=w, avg_factor=4.0),
        (ciou_loss(p, t, reduction="none") * w).sum() / (4.0 + torch.finfo(torch.float64).eps),
    )


def test_qfl_equals_its_definition():
    rng = np.random.default_rng(6)
    logits = rng.normal(0, 3, (40, 5))
    target = np.where(rng.uniform(size=(40, 5)) < 0.3, rng.uniform(size=(40, 5)), 0.0)
    got = quality_focal_loss(torch.tensor(logits), torch.tensor(target), reduction="none")
    want = [
        sum(qfl(x, y) for x, y in zip(row, trow, strict=True))
        for row, trow in zip(logits.tolist(), target.tolist(), strict=True)
    ]
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-10)
    # Large logits stay finite (computed from the logits, not from log(sigmoid)).
    big = quality_focal_loss(
        torch.tensor([[60.0, -60.0]]), torch.tensor([[0.0, 1.0]]), reduction="none"
    )
    assert bool(torch.isfinite(big).all()) and float(big) > 100


def test_qfl_label_form_weights_and_reductions():
    torch.manual_seed(0)
    logits = torch.randn(30, 4, dtype=torch.float64)
    labels = torch.randint(-1, 5, (30,))  # -1 and 4 are background
    quality = torch.rand(30, dtype=torch.float64)
    dense = torch.zeros(30, 4, dtype=torch.float64)
    pos = (labels >= 0) & (labels < 4)
    dense[pos, labels[pos]] = quality[pos]
    per_box = quality_focal_loss(logits, dense, reduction="none")
    torch.testing.assert_close(
        quality_focal_loss(logits, (labels, quality), reduction="none"), per_box
    )
    w = torch.rand(30, dtype=torch.float64)
    torch.testing.assert_close(quality_focal_loss(logits, dense, w, "sum"), (per_box * w).sum())
    torch.testing.assert_close(quality_focal_loss(logits, dense, w), (per_box * w).mean())
    w2 = torch.rand(30, 4, dtype=torch.float64)
    elem = quality_focal_loss(logits, dense, w2, "none")
    ref = torch.stack(
        [
            quality_focal_loss(logits[:, c : c + 1], dense[:, c : c + 1], w2[:, c], "none")
            for c in range(4)
        ],
        1,
    ).sum(1)
    torch.testing.assert_close(elem, ref)
    n_pos = int(pos.sum())
    torch.testing.assert_close(
        quality_focal_loss(logits, dense, avg_factor=n_pos),
        per_box.sum() / (n_pos + torch.finfo(torch.float64).eps),
    )
    module = QualityFocalLoss(loss_weight=0.5)
    torch.testing.assert_close(module(logits, dense), 0.5 * per_box.mean())
    with pytest.raises(ValueError, match="avg_factor"):
        quality_focal_loss(logits, dense, reduction="sum", avg_factor=3)
    with pytest.raises(ValueError, match="reduction"):
        weight_reduce_loss(per_box, reduction="max")
    empty = quality_focal_loss(logits[:0].requires_grad_(), dense[:0])
    assert float(empty.detach()) == 0.0 and empty.requires_grad


def test_qfl_gradcheck_and_gradient_sign():
    torch.manual_seed(1)
    logits = torch.randn(8, 3, dtype=torch.float64, requires_grad=True)
    target = torch.rand(8, 3, dtype=torch.float64)
    assert torch.autograd.gradcheck(
        lambda x: quality_focal_loss(x, target, reduction="none", beta=2.0), (logits,)
    )
    assert torch.autograd.gradcheck(
        lambda x: quality_focal_loss(x, target, reduction="none", beta=1.5), (logits,)
    )
    # The gradient pushes sigmoid(x) towards the quality target.
    (grad,) = torch.autograd.grad(quality_focal_loss(logits, target, reduction="sum"), logits)
    direction = torch.sign(torch.sigmoid(logits) - target)
    assert bool((torch.sign(grad) == direction).all())
