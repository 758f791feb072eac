"""Per-class matching, the two-stage cascade and cost matrices from geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from easypoly.association import (
    MatchResult,
    associate,
    cost_matrix,
    dto,
    hungarian,
    match_classes,
    two_stage,
)
from easypoly.config import load_config

INF = np.inf


def pairs(r: MatchResult) -> list[tuple[int, int]]:
    return [tuple(map(int, p)) for p in r.matches]


def test_match_classes_per_class_thresholds():
    blocks = {"car": np.array([[0.3, 0.9], [0.8, 0.5]]), "bus": np.array([[0.7]])}
    out = match_classes(blocks, {"car": 0.4, "bus": 1.0}, "dto")
    assert pairs(out["car"]) == [(0, 0)] and pairs(out["bus"]) == [(0, 0)]
    out = match_classes(blocks, 0.6, "hungarian")
    assert pairs(out["car"]) == [(0, 0), (1, 1)] and pairs(out["bus"]) == []
    out = match_classes(blocks, 1.0, lambda c, t: hungarian(c, 0.0))  # a callable matcher
    assert pairs(out["car"]) == []
    with pytest.raises(KeyError, match="no association threshold for class 'bus'"):
        match_classes(blocks, {"car": 1.0})
    assert match_classes({}, 1.0) == {}


def test_match_classes_concurrently_gives_the_same_result():
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(3)
    names = ["bicycle", "bus", "car", "pedestrian", "truck"]
    blocks = {n: rng.uniform(0, 2, (rng.integers(0, 30), rng.integers(0, 30))) for n in names}
    taus = dict(zip(names, [0.5, 1.0, 1.2, 1.5, 0.8], strict=True))
    serial = match_classes(blocks, taus, "dto")
    with ThreadPoolExecutor(2) as pool:
        parallel = match_classes(blocks, taus, "dto", executor=pool)
    assert list(parallel) == names
    for n in names:
        assert pairs(parallel[n]) == pairs(serial[n])


blocks_st = st.lists(
    st.tuples(
        st.integers(0, 4),
        st.integers(0, 4),
        st.floats(0.0, 2.0),
        st.integers(0, 2**31 - 1),
    ),
    min_size=1,
    max_size=4,
)


@settings(max_examples=100, deadline=None)
@given(blocks_st)
def test_block_api_equals_paper_tensor(specs):
    """Per-class DTO on blocks == paper eq. 1-5 on the class-stacked, inf-masked tensor."""
    blocks, taus, rows, cols = [], [], [], []
    r0 = c0 = 0
    for d, t, tau, seed in specs:
        blocks.append(np.random.default_rng(seed).uniform(0.0, 2.0, (d, t)))
        taus.append(tau)
        rows.append(np.arange(r0, r0 + d))
        cols.append(np.arange(c0, c0 + t))
        r0, c0 = r0 + d, c0 + t
    tensor = np.full((len(blocks), r0, c0), INF)
    for k, b in enumerate(blocks):
        tensor[k][np.ix_(rows[k], cols[k])] = b
    names = ["bicycle", "bus", "car", "truck"][: len(blocks)]
    per = match_classes(dict(zip(names, blocks, strict=True)), dict(zip(names, taus, strict=True)))
    union = sorted(p for k, n in enumerate(names) for p in pairs(per[n].remap(rows[k], cols[k])))
    assert union == pairs(dto(tensor, taus))


def test_two_stage_reassociates_leftovers_only():
    cost1 = np.array([[0.2, 1.5, INF], [1.4, 1.6, INF], [INF, INF, INF]])
    cost2 = np.array([[0.0, 0.0, 0.0], [0.5, 0.3, 0.9], [0.1, 0.8, 0.2]])
    res = two_stage(cost1, 1.0, cost2, 1.0, "hungarian")
    assert pairs(res.first) == [(0, 0)]
    assert pairs(res.second) == [(1, 1), (2, 2)]
    assert pairs(res.merged) == [(0, 0), (1, 1), (2, 2)]
    assert res.merged.unmatched_dets.size == 0 and res.merged.unmatched_trks.size == 0
    # a stricter stage-2 threshold and a different stage-2 matcher
    res = two_stage(cost1, 1.0, cost2, 0.25, "hungarian", "greedy")
    assert pairs(res.second) == [(2, 2)]
    assert res.merged.unmatched_dets.tolist() == [1] and res.merged.unmatched_trks.tolist() == [1]
    assert res.second.unmatched_dets.tolist() == [1]
    # disabled
    res = two_stage(cost1, 1.0, None)
    assert pairs(res.merged) == [(0, 0)] and res.second.matches.shape == (0, 2)


def test_two_stage_cost_function_sees_only_leftovers():
    seen = []

    def cost2(di, ti):
        seen.append((di.tolist(), ti.tolist()))
        return np.zeros((di.size, ti.size))

    res = two_stage(np.array([[0.1, INF], [INF, INF]]), 0.5, cost2, 1.0)
    assert seen == [([1], [1])] and pairs(res.merged) == [(0, 0), (1, 1)]
    with pytest.raises(ValueError, match="stage-2 cost function returned"):
        two_stage(np.full((2, 2), INF), 0.5, lambda di, ti: np.zeros((1, 1)), 1.0)
    with pytest.raises(ValueError, match="stage-2 cost has shape"):
        two_stage(np.full((2, 2), INF), 0.5, np.zeros((3, 3)), 1.0)
    empty = two_stage(np.zeros((0, 3)), 0.5, cost2, 1.0)
    assert empty.merged.unmatched_trks.tolist() == [0, 1, 2] and len(seen) == 1


@settings(max_examples=100, deadline=None)
@given(
    arrays(np.float64, (4, 3), elements=st.floats(0.0, 2.0)),
    arrays(np.float64, (4, 3), elements=st.floats(0.0, 2.0)),
    st.floats(0.0, 2.0),
    st.floats(0.0, 2.0),
)
def test_two_stage_properties(c1, c2, t1, t2):
    res = two_stage(c1, t1, c2, t2, "dto", "greedy")
    m = res.merged.matches
    assert len(set(m[:, 0].tolist())) == len(m) and len(set(m[:, 1].tolist())) == len(m)
    assert set(pairs(res.first)) | set(pairs(res.second)) == set(pairs(res.merged))
    assert not set(pairs(res.first)) & set(pairs(res.second))
    for i, j in pairs(res.second):
        assert c2[i, j] <= t2 and i in res.first.unmatched_dets and j in res.first.unmatched_trks


def box(x, y, yaw=0.0, w=2.0, length=4.0, h=1.5):
    return [x, y, 0.0, w, length, h, yaw]


def test_cost_matrix_gate_and_metric():
    det = np.array([box(0, 0), box(10, 0), box(0.5, 0)])
    trk = np.array([box(0, 0), box(2.5, 0)])
    c = cost_matrix("iou_bev", det, trk, gate_distance=3.0, backend="numpy")
    assert c.shape == (3, 2)
    assert c[0, 0] == pytest.approx(0.0) and np.isinf(c[1]).all()
    assert 0.0 < c[2, 0] < 1.0
    # (0,1): 2.5 m apart along x with length along x: IoU 1.5 / 6.5 overlap
    assert c[0, 1] == pytest.approx(1.0 - 1.5 / 6.5)
    d = cost_matrix("d_eucl", det, trk, backend="numpy")  # distance: cost is the distance (m)
    assert d[1, 0] >= 10.0 and np.isfinite(d).all()
    valid = np.array([[False, True], [True, True], [True, True]])
    assert np.isinf(cost_matrix("iou_bev", det, trk, valid=valid, backend="numpy")[0, 0])
    assert cost_matrix("giou_bev", np.zeros((0, 7)), trk).shape == (0, 2)
    g = cost_matrix("a_giou_3d", det, trk, gate_distance=30.0, backend="numpy")
    assert (g >= -1e-9).all() and (g <= 2.0 + 1e-9).all()


def test_associate_with_config_kwargs():
    cfg = load_config("easypoly")
    det = np.array([box(0, 0), box(20, 0), box(40, 0), box(60.0, 0.0, w=0.5, length=0.5)])
    trk = np.array([box(0.2, 0.1), box(20.5, 0.3), box(62.5, 0.0, w=0.5, length=0.5)])
    kw = cfg.association.kwargs("car")
    assert kw["matcher"] == "dto" and kw["metric"] == "a_giou_3d"
    assert kw["threshold"] == 1.235  # easypoly.yaml: Fast-Poly's car threshold 1.21, tuned + 0.025
    res = associate(det, trk, backend="numpy", **kw)
    assert pairs(res.merged) == [(0, 0), (1, 1)]
    assert res.merged.unmatched_dets.tolist() == [2, 3] and res.merged.unmatched_trks.tolist() == [
        2
    ]
    # stage 2 with a wider gate catches the far small pair that stage 1's gate forbids
    kw2 = {**kw, "stage2_metric": "d_eucl", "stage2_threshold": 3.0, "stage2_gate_distance": 5.0}
    res = associate(det, trk, backend="numpy", **kw2)
    assert pairs(res.second) == [(3, 2)] and pairs(res.merged) == [(0, 0), (1, 1), (3, 2)]
    off = load_config("easypoly", {"association.stage2.enabled": False}).association.kwargs("car")
    assert off["stage2_metric"] is None
    empty = associate(np.zeros((0, 7)), trk, backend="numpy", **kw)
    assert empty.merged.unmatched_trks.tolist() == [0, 1, 2]


@settings(max_examples=100, deadline=None)
@given(blocks_st, st.sampled_from(["hungarian", "greedy", "mnn", "dto"]))
def test_one_masked_solve_equals_per_class_solves(specs, name):
    """Classes never compete: one solve of the class-masked (inf off-block) matrix gives the
    union of the per-class solves (same pairs; for the optimal solvers, same size and cost)."""
    from easypoly.association import get_matcher

    blocks, rows, cols = [], [], []
    r0 = c0 = 0
    for d, t, _, seed in specs:
        blocks.append(np.random.default_rng(seed).uniform(0.0, 2.0, (d, t)))
        rows.append(np.arange(r0, r0 + d))
        cols.append(np.arange(c0, c0 + t))
        r0, c0 = r0 + d, c0 + t
    full = np.full((r0, c0), INF)
    for k, b in enumerate(blocks):
        full[np.ix_(rows[k], cols[k])] = b
    tau = 1.0
    solve = get_matcher(name)
    union = sorted(
        p for k, b in enumerate(blocks) for p in pairs(solve(b, tau).remap(rows[k], cols[k]))
    )
    whole = solve(full, tau)
    if name in ("greedy", "mnn", "dto"):
        assert pairs(whole) == union
    else:
        assert len(whole.matches) == len(union)
        assert whole.total_cost(full) == pytest.approx(sum(full[i, j] for i, j in union), abs=1e-9)
