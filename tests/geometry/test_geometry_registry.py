"""Similarity registry: names, floors, class masks and centre-distance gates."""

import itertools

import numpy as np
import pytest

from easypoly import geometry as g
from easypoly.errors import InputError
from easypoly.geometry import METRICS, candidate_pairs, center_distance, class_mask, similarity


def _boxes(n, seed, spread=30.0):
    rng = np.random.default_rng(seed)
    b = np.empty((n, 7))
    b[:, :2] = rng.uniform(-spread, spread, (n, 2))
    b[:, 2] = rng.uniform(-1, 1, n)
    b[:, 3:6] = rng.uniform(0.5, 5.0, (n, 3))
    b[:, 6] = rng.uniform(-np.pi, np.pi, n)
    return b


def test_registry_names_and_kinds():
    expected = {
        "iou_bev",
        "iou_3d",
        "giou_bev",
        "giou_3d",
        "a_iou_bev",
        "a_giou_bev",
        "a_giou_3d",
        "d_eucl",
        "d_center",
        "d_center_3d",
    }
    assert set(METRICS) == expected
    assert {n for n, m in METRICS.items() if m.is_distance} == {"d_eucl", "d_center", "d_center_3d"}
    assert METRICS["iou_bev"].floor == 0.0
    assert METRICS["a_giou_3d"].floor == -1.0
    assert METRICS["d_eucl"].floor == -np.inf


def test_unknown_metric_names_the_known_ones():
    with pytest.raises(InputError, match="known metrics: iou_bev"):
        g.get_metric("iou_2d")
    with pytest.raises(ValueError, match="already registered"):
        g.register_metric(METRICS["iou_bev"])


@pytest.mark.parametrize("name", sorted(METRICS))
def test_ungated_similarity_equals_pairwise(name):
    a, b = _boxes(12, 0, spread=3), _boxes(9, 1, spread=3)
    sim = similarity(name, a, b)
    values = g.pair_values(name, a, b, np.repeat(np.arange(12), 9), np.tile(np.arange(9), 12))
    values = values.reshape(12, 9)
    expected = 1.0 - values if METRICS[name].is_distance else values
    np.testing.assert_allclose(sim, expected, atol=1e-12)
    if hasattr(g, name):
        np.testing.assert_allclose(getattr(g, name)(a, b), values, atol=1e-12)


def test_distance_similarity_gives_cost_equal_to_distance():
    a, b = _boxes(5, 2), _boxes(4, 3)
    np.testing.assert_allclose(1.0 - similarity("d_center", a, b), center_distance(a, b))
    np.testing.assert_allclose(1.0 - similarity("d_eucl", a, b), g.d_eucl(a, b))
    d3 = np.linalg.norm(a[:, None, :3] - b[None, :, :3], axis=-1)
    np.testing.assert_allclose(1.0 - similarity("d_center_3d", a, b), d3, atol=1e-12)


@pytest.mark.parametrize("name", sorted(METRICS))
def test_gates_and_masks_fill_the_floor(name):
    a, b = _boxes(40, 4), _boxes(30, 5)
    la = np.arange(40) % 3
    lb = np.arange(30) % 3
    full = similarity(name, a, b)
    gated = similarity(name, a, b, labels_a=la, labels_b=lb, max_dist=8.0)
    allowed = (center_distance(a, b) <= 8.0) & class_mask(la, lb)
    assert allowed.any() and (~allowed).any()
    np.testing.assert_allclose(gated[allowed], full[allowed], atol=1e-12)
    assert np.all(gated[~allowed] == METRICS[name].floor)


def test_valid_mask_and_labels_combine():
    a, b = _boxes(10, 6, spread=2), _boxes(8, 7, spread=2)
    valid = np.random.default_rng(0).random((10, 8)) < 0.5
    la, lb = np.arange(10) % 2, np.arange(8) % 2
    sim = similarity("giou_bev", a, b, valid, labels_a=la, labels_b=lb)
    allowed = valid & class_mask(la, lb)
    np.testing.assert_allclose(sim[allowed], similarity("giou_bev", a, b)[allowed])
    assert np.all(sim[~allowed] == -1.0)


def test_candidate_pairs_match_brute_force():
    a, b = _boxes(80, 8), _boxes(70, 9)
    la, lb = np.arange(80) % 4, np.arange(70) % 4
    valid = np.random.default_rng(1).random((80, 70)) < 0.7
    for max_dist, labels, mask, backend in itertools.product(
        (0.5, 5.0, 25.0, None), ((None, None), (la, lb)), (None, valid), ("numba", "numpy")
    ):
        gates = dict(max_dist=max_dist, valid=mask, labels_a=labels[0], labels_b=labels[1])
        ia, ib = candidate_pairs(a, b, **gates, backend=backend)
        want = np.ones((80, 70), dtype=bool) if mask is None else mask.copy()
        if max_dist is not None:
            want &= center_distance(a, b) <= max_dist
        if labels[0] is not None:
            want &= class_mask(la, lb)
        got = np.zeros((80, 70), dtype=bool)
        got[ia, ib] = True
        assert len(ia) == want.sum()  # no duplicates
        np.testing.assert_array_equal(got, want)
        assert np.all(np.diff(ia) >= 0)
        if backend == "numba":
            other = candidate_pairs(a, b, **gates, backend="numpy")
            np.testing.assert_array_equal(ia, other[0])
            np.testing.assert_array_equal(ib, other[1])


def test_empty_inputs():
    empty = np.zeros((0, 7))
    some = _boxes(3, 10)
    for name in METRICS:
        assert similarity(name, empty, some).shape == (0, 3)
        assert similarity(name, some, empty, max_dist=3.0).shape == (3, 0)
    assert g.iou_bev(empty, empty).shape == (0, 0)
    ia, ib = candidate_pairs(some, empty, max_dist=1.0)
    assert ia.size == ib.size == 0


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match=r"\(N, 7\)"):
        similarity("iou_bev", np.zeros((2, 6)), np.zeros((2, 7)))
    with pytest.raises(ValueError, match="valid must have shape"):
        similarity("iou_bev", np.zeros((2, 7)), np.zeros((3, 7)), np.ones((3, 2), bool))
    with pytest.raises(ValueError, match="both labels"):
        candidate_pairs(np.zeros((2, 7)), np.zeros((2, 7)), labels_a=np.zeros(2))
