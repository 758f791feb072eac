"""Parity of the exact rotated overlaps with Shapely, and of the numba and numpy paths."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly import geometry as g
from easypoly.geometry import registry

shapely = pytest.importorskip("shapely")
from shapely.geometry import MultiPoint, Polygon  # noqa: E402


def _boxes(n, seed, spread=4.0):
    rng = np.random.default_rng(seed)
    b = np.empty((n, 7))
    b[:, :2] = rng.uniform(-spread, spread, (n, 2))
    b[:, 2] = rng.uniform(-1, 1, n)
    b[:, 3:6] = rng.uniform(0.3, 5.0, (n, 3))
    b[:, 6] = rng.uniform(-np.pi, np.pi, n)
    return b


def _special_pairs():
    """Degenerate cases: identical, contained, touching edges and corners, shared edges."""
    base = np.array([0.0, 0.0, 0.0, 2.0, 4.0, 1.5, 0.3])
    a, b = [], []

    def add(x, y):
        a.append(x)
        b.append(y)

    add(base, base)
    add(base, base + [0, 0, 0, 0, 0, 0, np.pi])  # yaw + pi: the same rectangle
    add(base, base * [1, 1, 1, 0.5, 0.5, 1, 1])  # contained
    c, s = np.cos(0.3), np.sin(0.3)
    add(base, base + [4 * c, 4 * s, 0, 0, 0, 0, 0])  # sharing a short edge (touching)
    add(base, base + [2 * c, 2 * s, 0, 0, 0, 0, 0])  # half overlap along the length
    add(base, base + [-2 * s, 2 * c, 0, 0, 0, 0, 0])  # sharing a long edge
    add(base, base + [0, 0, 0, 0, 0, 0, 0.5 * np.pi])  # cross
    add(base, base + [4 * c - 2 * s, 4 * s + 2 * c, 0, 0, 0, 0, 0])  # touching at a corner
    add(base, base + [100.0, 0, 0, 0, 0, 0, 0])  # far apart
    return np.array(a), np.array(b)


def _oracle(a7, b7):
    """(inter, hull, union) areas per pair from Shapely. The intersection is computed on a 1 nm
    grid: GEOS's floating overlay returns 0 for a box lying inside another along two shared
    edges that rounding has moved by 1e-16 m (a contact case Hypothesis finds)."""
    ca, cb = g.corners_bev(a7), g.corners_bev(b7)
    inter, hull = [], []
    for pa, pb in zip(ca, cb, strict=True):
        inter.append(shapely.intersection(Polygon(pa), Polygon(pb), grid_size=1e-9).area)
        hull.append(MultiPoint(np.vstack([pa, pb])).convex_hull.area)
    inter, hull = np.array(inter), np.array(hull)
    union = a7[:, 3] * a7[:, 4] + b7[:, 3] * b7[:, 4] - inter
    return inter, hull, union


def _all_pairs():
    a, b = _boxes(40, 0), _boxes(35, 1)
    ia = np.repeat(np.arange(40), 35)
    ib = np.tile(np.arange(35), 40)
    sa, sb = _special_pairs()
    return np.vstack([a[ia], sa]), np.vstack([b[ib], sb])


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_intersection_and_hull_areas_match_shapely(backend):
    a7, b7 = _all_pairs()
    k = np.arange(len(a7))
    inter, hull = g.bev_overlap(a7, b7, k, k, want_hull=True, backend=backend)
    o_inter, o_hull, _ = _oracle(a7, b7)
    np.testing.assert_allclose(inter, o_inter, atol=1e-9)
    np.testing.assert_allclose(hull, o_hull, atol=1e-9)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_rotated_metrics_match_shapely_formulas(backend):
    a7, b7 = _all_pairs()
    k = np.arange(len(a7))
    inter, hull, union = _oracle(a7, b7)
    top = np.minimum(a7[:, 2] + a7[:, 5] / 2, b7[:, 2] + b7[:, 5] / 2)
    bot = np.maximum(a7[:, 2] - a7[:, 5] / 2, b7[:, 2] - b7[:, 5] / 2)
    oh = np.maximum(top - bot, 0)
    span = np.maximum(a7[:, 2] + a7[:, 5] / 2, b7[:, 2] + b7[:, 5] / 2) - np.minimum(
        a7[:, 2] - a7[:, 5] / 2, b7[:, 2] - b7[:, 5] / 2
    )
    i3 = inter * oh
    u3 = np.prod(a7[:, 3:6], 1) + np.prod(b7[:, 3:6], 1) - i3
    expected = {
        "iou_bev": inter / union,
        "giou_bev": inter / union - (hull - union) / hull,
        "iou_3d": i3 / u3,
        "giou_3d": i3 / u3 - (hull * span - u3) / (hull * span),
    }
    for name, want in expected.items():
        got = registry.pair_values(name, a7, b7, k, k, backend=backend)
        np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=1e-9, err_msg=name)


def test_envelope_metrics_match_shapely_boxes():
    a7, b7 = _all_pairs()
    k = np.arange(len(a7))
    ea, eb = g.envelope_bev(a7), g.envelope_bev(b7)
    want_iou, want_giou = [], []
    for x, y in zip(ea, eb, strict=True):
        pa = shapely.box(*x)
        pb = shapely.box(*y)
        inter = pa.intersection(pb).area
        union = pa.area + pb.area - inter
        enclosing = shapely.box(*np.minimum(x[:2], y[:2]), *np.maximum(x[2:], y[2:])).area
        want_iou.append(inter / union)
        want_giou.append(inter / union - (enclosing - union) / enclosing)
    for backend in ("numba", "numpy"):
        got_iou = registry.pair_values("a_iou_bev", a7, b7, k, k, backend=backend)
        got_giou = registry.pair_values("a_giou_bev", a7, b7, k, k, backend=backend)
        np.testing.assert_allclose(got_iou, want_iou, atol=1e-9)
        np.testing.assert_allclose(got_giou, want_giou, atol=1e-9)


@pytest.mark.parametrize("name", sorted(g.METRICS))
def test_numba_and_numpy_backends_agree(name):
    a7, b7 = _all_pairs()
    k = np.arange(len(a7))
    fast = registry.pair_values(name, a7, b7, k, k, backend="numba")
    slow = registry.pair_values(name, a7, b7, k, k, backend="numpy")
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)


def test_far_from_origin_loses_no_precision():
    a7, b7 = _all_pairs()
    k = np.arange(len(a7))
    shift = np.array([2500.0, -1800.0, 3.0, 0, 0, 0, 0])
    for name in ("iou_bev", "giou_3d"):
        for backend in ("numba", "numpy"):
            near = registry.pair_values(name, a7, b7, k, k, backend=backend)
            far = registry.pair_values(name, a7 + shift, b7 + shift, k, k, backend=backend)
            np.testing.assert_allclose(far, near, atol=1e-9)


coord = st.floats(-6.0, 6.0, allow_nan=False)
size = st.floats(0.2, 8.0, allow_nan=False)
box = st.tuples(coord, coord, st.just(0.0), size, size, size, st.floats(-4.0, 4.0)).map(np.array)


@st.composite
def contact_pairs(draw):
    """A box and another placed against it: shifted by multiples of its half sizes along its
    axes, turned by a multiple of pi/2, rescaled (shared edges, corners, containment)."""
    a = draw(box)
    b = a.copy()
    c, s = np.cos(a[6]), np.sin(a[6])
    along = 0.5 * a[4] * draw(st.integers(-4, 4))
    across = 0.5 * a[3] * draw(st.integers(-4, 4))
    b[0] += c * along - s * across
    b[1] += s * along + c * across
    b[3:6] *= draw(st.sampled_from([0.5, 1.0, 2.0]))
    b[6] += 0.5 * np.pi * draw(st.integers(0, 3))
    return a, b


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@settings(max_examples=80, deadline=None)
@given(ab=contact_pairs())
def test_contact_cases_match_shapely(backend, ab):
    a7, b7 = ab[0][None], ab[1][None]
    inter, hull = g.bev_overlap(a7, b7, [0], [0], want_hull=True, backend=backend)
    o_inter, o_hull, _ = _oracle(a7, b7)
    np.testing.assert_allclose(inter, o_inter, atol=1e-8)
    np.testing.assert_allclose(hull, o_hull, atol=1e-8)
