"""Hypothesis properties of every pair metric, on both backends."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.geometry import METRICS, registry

OVERLAPS = sorted(n for n, m in METRICS.items() if not m.is_distance)
ROTATED = [n for n in OVERLAPS if not n.startswith("a_")]
BACKENDS = ["numba", "numpy"]

coord = st.floats(-6.0, 6.0, allow_nan=False)
size = st.floats(0.2, 8.0, allow_nan=False)
yaw = st.floats(-np.pi, np.pi, allow_nan=False)
box = st.tuples(coord, coord, st.floats(-2.0, 2.0), size, size, size, yaw).map(np.array)


def _derived(a, steps, turn, scale):
    """A box placed against ``a``: shifted by multiples of its half sizes along its own axes,
    turned by a multiple of pi/2 and rescaled: shared edges, touching corners, containment."""
    b = a.copy()
    c, s = np.cos(a[6]), np.sin(a[6])
    along, across = 0.5 * a[4] * steps[0], 0.5 * a[3] * steps[1]
    b[0] += c * along - s * across
    b[1] += s * along + c * across
    b[3:6] *= scale
    b[6] += 0.5 * np.pi * turn
    return b


@st.composite
def pairs(draw):
    """Independent boxes, or a box and one placed against it (degenerate contacts)."""
    a = draw(box)
    if draw(st.booleans()):
        return a, draw(box)
    steps = draw(st.tuples(st.integers(-4, 4), st.integers(-4, 4)))
    return a, _derived(a, steps, draw(st.integers(0, 3)), draw(st.sampled_from([0.5, 1.0, 2.0])))


pair = pairs()
motion = st.tuples(st.floats(-300.0, 300.0), st.floats(-300.0, 300.0), st.floats(-5.0, 5.0), yaw)

SETTINGS = settings(max_examples=60, deadline=None)


def value(name, a, b, backend):
    return registry.pair_values(name, a[None], b[None], [0], [0], backend=backend)[0]


def moved(box7, dx, dy, dz, theta, rotate=True):
    out = box7.copy()
    c, s = (np.cos(theta), np.sin(theta)) if rotate else (1.0, 0.0)
    out[0] = c * box7[0] - s * box7[1] + dx
    out[1] = s * box7[0] + c * box7[1] + dy
    out[2] = box7[2] + dz
    if rotate:
        out[6] = box7[6] + theta
    return out


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", OVERLAPS)
@SETTINGS
@given(ab=pair)
def test_bounds_and_symmetry(name, backend, ab):
    a, b = ab
    v = value(name, a, b, backend)
    low = -1.0 if name.startswith(("giou", "a_giou")) else 0.0
    assert low <= v <= 1.0
    assert value(name, b, a, backend) == pytest.approx(v, abs=1e-9)


@pytest.mark.parametrize("name", sorted(METRICS))
@SETTINGS
@given(ab=pair)
def test_backends_agree(name, ab):
    """To 1e-7: the numba kernel clips polygons, the numpy twin enumerates vertices with a
    1e-9 inside tolerance, so boxes sharing an edge to rounding differ by ~1e-8 m^2."""
    a, b = ab
    assert value(name, a, b, "numba") == pytest.approx(value(name, a, b, "numpy"), abs=1e-7)


@pytest.mark.parametrize("name", ["giou_bev", "giou_3d", "iou_bev"])
def test_backends_agree_on_near_degenerate_pairs(name):
    """20,000 pairs of nested, touching and nearly coincident boxes, turned by 0 to 1e-2 rad
    (and pi / 2, pi) and shifted by 0 to 3 m: the hull of nearly collinear or coincident corners
    once gave GIoU 0.25 for 1.0."""
    from easypoly.geometry import registry

    rng = np.random.default_rng(0)
    n = 20_000
    a, b = np.zeros((n, 7)), np.zeros((n, 7))
    a[:, 3:6] = rng.choice([0.5, 1.0, 2.0, 4.0], (n, 3))
    b[:, 3:6] = np.where(rng.random((n, 1)) < 0.5, a[:, 3:6], rng.choice([1.0, 2.0, 5.0], (n, 3)))
    a[:, 6] = rng.choice([0.0, np.pi / 2, 1.0, -2.0], n)
    turn = rng.choice([0, 1e-12, 1e-10, 6e-8, 1e-6, 1e-4, 1e-2, np.pi / 2, np.pi], n)
    b[:, 6] = a[:, 6] + turn * rng.choice([-1, 1], n)
    b[:, :2] = rng.choice([0.0, 1e-9, 1e-7, 1e-5, 0.25, 0.5, 1.0, 3.0], (n, 2))
    k = np.arange(n)
    fast = registry.pair_values(name, a, b, k, k, backend="numba")
    slow = registry.pair_values(name, a, b, k, k, backend="numpy")
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-7)


@pytest.mark.parametrize("backend", BACKENDS)
def test_hull_of_nearly_collinear_corners(backend):
    """A box inside a longer one turned by 1e-10 rad: the hull is the longer box (GIoU = IoU =
    0.8); the numpy hull once took a short edge beside the long one and counted it twice."""
    a = np.array([0.0, 0.0, 0.0, 1.0, 4.0, 1.0, 0.0])
    b = np.array([0.0, 0.0, 0.0, 1.0, 5.0, 1.0, 1e-10])
    assert value("giou_bev", a, b, backend) == pytest.approx(0.8, abs=1e-9)
    # two unit boxes 6e-8 rad apart: corners 3e-8 m apart are one corner (the hull is 1, not 4)
    c = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0])
    d = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 6e-8])
    assert value("giou_bev", c, d, backend) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(METRICS))
@SETTINGS
@given(a=box)
def test_identical_boxes(name, backend, a):
    expected = 0.0 if METRICS[name].is_distance else 1.0
    assert value(name, a, a, backend) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ROTATED + ["d_eucl", "d_center"])
@SETTINGS
@given(ab=pair, m=motion)
def test_invariant_under_shared_rigid_motion(name, backend, ab, m):
    a, b = ab
    before = value(name, a, b, backend)
    after = value(name, moved(a, *m), moved(b, *m), backend)
    assert after == pytest.approx(before, abs=1e-8, rel=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", [n for n in OVERLAPS if n.startswith("a_")])
@SETTINGS
@given(ab=pair, m=motion)
def test_envelope_metrics_invariant_under_shared_translation(name, backend, ab, m):
    a, b = ab
    before = value(name, a, b, backend)
    after = value(name, moved(a, *m, rotate=False), moved(b, *m, rotate=False), backend)
    assert after == pytest.approx(before, abs=1e-8, rel=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", OVERLAPS + ["d_center"])
@SETTINGS
@given(ab=pair, flip_a=st.booleans())
def test_invariant_under_yaw_plus_pi(name, backend, ab, flip_a):
    a, b = ab
    before = value(name, a, b, backend)
    if flip_a:
        a = a + np.array([0, 0, 0, 0, 0, 0, np.pi])
    else:
        b = b + np.array([0, 0, 0, 0, 0, 0, np.pi])
    assert value(name, a, b, backend) == pytest.approx(before, abs=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
@SETTINGS
@given(ab=pair)
def test_giou_is_at_most_iou_and_rotated_iou_3d_at_most_bev(backend, ab):
    a, b = ab
    assert value("giou_bev", a, b, backend) <= value("iou_bev", a, b, backend) + 1e-12
    assert value("giou_3d", a, b, backend) <= value("iou_3d", a, b, backend) + 1e-12
    assert value("a_giou_bev", a, b, backend) <= value("a_iou_bev", a, b, backend) + 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
@SETTINGS
@given(ab=pair)
def test_d_eucl_definition(backend, ab):
    a, b = ab
    expected = np.linalg.norm(a[:6] - b[:6]) * (2.0 - np.cos(a[6] - b[6]))
    assert value("d_eucl", a, b, backend) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    flipped = b + np.array([0, 0, 0, 0, 0, 0, np.pi])
    # The yaw factor punishes heading flips: d_eucl is heading-sensitive by design.
    assert value("d_eucl", a, flipped, backend) == pytest.approx(
        np.linalg.norm(a[:6] - b[:6]) * (2.0 + np.cos(a[6] - b[6])), rel=1e-9, abs=1e-9
    )
