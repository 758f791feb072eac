"""Pair matchers per class, association stages (gated costs from geometry) and the cascade."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from easypoly.association import (
    AssociationStage,
    Cascade,
    MatchResult,
    PerClassMatcher,
    dto,
    get_matcher,
    pair_matcher,
)
from easypoly.classes import BUILTIN_CLASSES, CLASS_ID
from easypoly.config import load_config
from easypoly.geometry.registry import get_metric
from easypoly.tracking import build_stages

INF = np.inf
CAR, BUS = CLASS_ID["car"], CLASS_ID["bus"]


def pairs(r: MatchResult) -> list[tuple[int, int]]:
    return [tuple(map(int, p)) for p in r.matches]


def sorted_pairs(rows, cols) -> list[tuple[int, int]]:
    return sorted(zip(np.asarray(rows).tolist(), np.asarray(cols).tolist(), strict=True))


def block_problem(blocks):
    """Candidate pairs of class blocks on the diagonal of one (D, T) problem: (ia, ib, cost,
    group, shape, row offsets, column offsets); every cell of a block is a candidate."""
    ia, ib, cost, group, rows, cols = [], [], [], [], [], []
    r0 = c0 = 0
    for g, block in enumerate(blocks):
        d, t = block.shape
        i, j = np.nonzero(np.ones((d, t), dtype=bool))
        ia.append(i + r0)
        ib.append(j + c0)
        cost.append(block[i, j])
        group.append(np.full(i.size, g, dtype=np.int64))
        rows.append(np.arange(r0, r0 + d))
        cols.append(np.arange(c0, c0 + t))
        r0, c0 = r0 + d, c0 + t
    cat = [np.concatenate(x) if x else np.zeros(0) for x in (ia, ib, cost, group)]
    ia, ib, cost, group = cat[0].astype(np.int64), cat[1].astype(np.int64), cat[2], cat[3]
    return ia, ib, cost, group.astype(np.int64), (r0, c0), rows, cols


def test_per_class_thresholds_and_matchers():
    """Each pair carries its class's threshold; per-class matchers solve their classes only."""
    car = np.array([[0.3, 0.9], [0.8, 0.5]])
    bus = np.array([[0.7]])
    ia, ib, cost, g, shape, _, _ = block_problem([car, bus])
    label = np.where(g == 0, CAR, BUS)
    tau = np.where(label == CAR, 0.4, 1.0)
    assert sorted_pairs(*pair_matcher("dto")(ia, ib, cost, tau, shape, label)) == [(0, 0), (2, 2)]
    tau = np.full(ia.size, 0.6)
    hung = pair_matcher("hungarian")(ia, ib, cost, tau, shape, label)
    assert sorted_pairs(*hung) == [(0, 0), (1, 1)]
    of_car = np.zeros(len(BUILTIN_CLASSES), dtype=bool)
    of_car[CAR] = True
    per_class = PerClassMatcher(((pair_matcher("greedy"), of_car), (pair_matcher("dto"), ~of_car)))
    tau = np.where(label == CAR, 0.85, 0.6)
    # car by greedy: (0, 0) at 0.3, then (1, 1) at 0.5; bus by DTO: its only pair is above 0.6
    assert sorted_pairs(*per_class(ia, ib, cost, tau, shape, label)) == [(0, 0), (1, 1)]
    none = PerClassMatcher(((pair_matcher("dto"), np.zeros(len(BUILTIN_CLASSES), dtype=bool)),))
    rows, cols = none(ia, ib, cost, tau, shape, label)
    assert rows.size == cols.size == 0 and rows.dtype == np.int64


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
def test_dto_pairs_equal_paper_tensor(specs):
    """DTO on the pairs of class blocks, each with its threshold, == paper eq. 1-5 on the
    class-stacked, inf-masked tensor."""
    blocks = [np.random.default_rng(seed).uniform(0.0, 2.0, (d, t)) for d, t, _, seed in specs]
    taus = np.array([tau for _, _, tau, _ in specs])
    ia, ib, cost, group, shape, rows, cols = block_problem(blocks)
    tensor = np.full((len(blocks), *shape), INF)
    for k, b in enumerate(blocks):
        tensor[k][np.ix_(rows[k], cols[k])] = b
    got = pair_matcher("dto")(ia, ib, cost, taus[group], shape, group)
    assert sorted_pairs(*got) == pairs(dto(tensor, taus))


@settings(max_examples=100, deadline=None)
@given(blocks_st, st.sampled_from(["hungarian", "greedy", "mnn", "dto"]))
def test_one_solve_on_pairs_equals_per_class_dense_solves(specs, name):
    """Classes never compete: one solve over every class's pairs gives the union of the dense
    per-class solves (same pairs; for the optimal solvers, same size and cost)."""
    blocks = [np.random.default_rng(seed).uniform(0.0, 2.0, (d, t)) for d, t, _, seed in specs]
    ia, ib, cost, group, shape, rows, cols = block_problem(blocks)
    tau = 1.0
    solve = get_matcher(name)
    union = sorted(
        p for k, b in enumerate(blocks) for p in pairs(solve(b, tau).remap(rows[k], cols[k]))
    )
    got = sorted_pairs(*pair_matcher(name)(ia, ib, cost, np.full(ia.size, tau), shape, group))
    if name in ("greedy", "mnn", "dto"):
        assert got == union
    else:
        full = np.full(shape, INF)
        full[ia, ib] = cost
        assert len(got) == len(union)
        assert sum(full[i, j] for i, j in got) == pytest.approx(
            sum(full[i, j] for i, j in union), abs=1e-9
        )


class TableMetric:
    """A fake overlap metric: boxes carry their row in z; similarity ``1 - cost[i, j]``."""

    name = "table"

    def __init__(self, cost: np.ndarray, seen: list | None = None) -> None:
        self.cost, self.seen = cost, seen

    def pairs(self, a7, b7, ia, ib):
        i, j = a7[ia, 2].astype(int), b7[ib, 2].astype(int)
        if self.seen is not None:
            self.seen.append((sorted(set(i.tolist())), sorted(set(j.tolist()))))
        return 1.0 - self.cost[i, j]

    def to_similarity(self, values):
        return values


def stage(cost, threshold, matcher="hungarian", seen=None) -> AssociationStage:
    """A stage whose pair costs are the (D, T) table ``cost`` for boxes from :func:`boxes`."""
    tau = np.full(len(BUILTIN_CLASSES), threshold)
    metric = TableMetric(np.asarray(cost, dtype=float), seen)
    of_class = np.zeros(len(BUILTIN_CLASSES), dtype=np.int64)
    return AssociationStage(of_class, (metric,), tau, 10.0, pair_matcher(matcher))


def boxes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n car boxes at the origin, their row in z, and their class ids."""
    box7 = np.zeros((n, 7))
    box7[:, 2] = np.arange(n)
    box7[:, 3:6] = 1.0
    return box7, np.full(n, CAR)


def run(cascade: Cascade, n_det: int, n_trk: int, n_high: int | None = None):
    det7, det_label = boxes(n_det)
    trk7, trk_label = boxes(n_trk)
    n_high = n_det if n_high is None else n_high
    result = cascade(det7, det_label, n_high, trk7, trk_label, lambda: 0.0, 0.0)
    return sorted_pairs(result.det, result.trk)


def test_stage2_reassociates_leftovers_only():
    cost1 = np.array([[0.2, 1.5, INF], [1.4, 1.6, INF], [INF, INF, INF]])
    cost2 = np.array([[0.0, 0.0, 0.0], [0.5, 0.3, 0.9], [0.1, 0.8, 0.2]])
    seen: list = []
    assert run(Cascade(stage(cost1, 1.0)), 3, 3) == [(0, 0)]
    both = Cascade(stage(cost1, 1.0), stage(cost2, 1.0, seen=seen))
    assert run(both, 3, 3) == [(0, 0), (1, 1), (2, 2)]
    assert seen == [([1, 2], [1, 2])]  # stage 2 sees detections 1, 2 and tracks 1, 2 only
    # a stricter stage-2 threshold and a different stage-2 matcher
    strict = Cascade(stage(cost1, 1.0), stage(cost2, 0.25, "greedy"))
    assert run(strict, 3, 3) == [(0, 0), (2, 2)]
    assert run(Cascade(stage(cost1, 1.0)), 0, 3) == []
    # every track matched by stage 1: stage 2 is not run
    seen.clear()
    done = Cascade(stage([[0.1]], 1.0), stage([[0.0]], 1.0, seen=seen))
    assert run(done, 1, 1) == [(0, 0)] and seen == []


def test_low_score_stage_offers_low_detections_to_unmatched_tracks():
    """Rows from n_high are low-score detections: stage 1 never sees them, the low stage
    offers them to the tracks stage 1 left."""
    cost1 = np.array([[0.1, 0.9], [0.0, 0.0]])  # row 1 is low-score: never in stage 1
    low_cost = np.array([[INF, INF], [0.3, 0.4]])  # the low detection against tracks 0, 1
    seen: list = []
    cascade = Cascade(stage(cost1, 0.5), low=stage(low_cost, 0.5, seen=seen))
    assert run(cascade, 2, 2, n_high=1) == [(0, 0), (1, 1)]
    assert seen == [([1], [1])]
    assert run(Cascade(stage(cost1, 0.5)), 2, 2, n_high=1) == [(0, 0)]


EIGHTHS = st.integers(0, 16).map(lambda k: k / 8)  # exact through 1 - (1 - cost)


@settings(max_examples=100, deadline=None)
@given(
    arrays(np.float64, (4, 3), elements=EIGHTHS),
    arrays(np.float64, (4, 3), elements=EIGHTHS),
    EIGHTHS,
    EIGHTHS,
)
def test_cascade_properties(c1, c2, t1, t2):
    """Stage 2 adds pairs within its threshold between what stage 1 left; no row or column is
    matched twice."""
    first = run(Cascade(stage(c1, t1, "dto")), 4, 3)
    merged = run(Cascade(stage(c1, t1, "dto"), stage(c2, t2, "greedy")), 4, 3)
    assert len({i for i, _ in merged}) == len(merged) == len({j for _, j in merged})
    assert set(first) <= set(merged)
    used_d, used_t = {i for i, _ in first}, {j for _, j in first}
    for i, j in set(merged) - set(first):
        assert c2[i, j] <= t2 and i not in used_d and j not in used_t


def box(x, y, yaw=0.0, w=2.0, length=4.0, h=1.5):
    return [x, y, 0.0, w, length, h, yaw]


def geometry_stage(metric: str, gate: float, threshold: float = 2.0) -> AssociationStage:
    of_class = np.zeros(len(BUILTIN_CLASSES), dtype=np.int64)
    tau = np.full(len(BUILTIN_CLASSES), threshold)
    return AssociationStage(of_class, (get_metric(metric),), tau, gate, pair_matcher("dto"))


def test_stage_costs_gate_and_metric():
    det = np.array([box(0, 0), box(10, 0), box(0.5, 0)])
    trk = np.array([box(0, 0), box(2.5, 0)])
    label_d, label_t = np.full(3, CAR), np.full(2, CAR)
    ia, ib, cost = geometry_stage("iou_bev", 3.0).costs(det, trk, label_d, label_t)
    c = dict(zip(zip(ia.tolist(), ib.tolist(), strict=True), cost.tolist(), strict=True))
    assert set(c) == {(0, 0), (0, 1), (2, 0), (2, 1)}  # detection 1 is beyond the gate
    assert c[(0, 0)] == pytest.approx(0.0) and 0.0 < c[(2, 0)] < 1.0
    # (0, 1): 2.5 m apart along x with length along x: IoU 1.5 / 6.5
    assert c[(0, 1)] == pytest.approx(1.0 - 1.5 / 6.5)
    ia, ib, cost = geometry_stage("d_eucl", 30.0).costs(det, trk, label_d, label_t)
    assert cost[(ia == 1) & (ib == 0)][0] == pytest.approx(10.0)  # distance: cost in m
    # other classes are never candidates; nothing to compare gives None
    ia, _, _ = geometry_stage("iou_bev", 3.0).costs(det, trk, np.array([CAR, CAR, BUS]), label_t)
    assert 2 not in ia.tolist()
    giou = geometry_stage("giou_bev", 3.0)
    assert giou.costs(np.zeros((0, 7)), trk, label_d[:0], label_t) is None
    assert giou.costs(det[1:2], trk, label_d[:1], label_t) is None  # 7.5 m from the nearest
    _, _, g = geometry_stage("a_giou_3d", 30.0).costs(det, trk, label_d, label_t)
    assert (g >= -1e-9).all() and (g <= 2.0 + 1e-9).all()


def test_config_cascade_matches_and_widened_stage2():
    det = np.array([box(0, 0), box(20, 0), box(40, 0), box(60.0, 0.0, w=0.5, length=0.5)])
    trk = np.array([box(0.2, 0.1), box(20.5, 0.3), box(62.5, 0.0, w=0.5, length=0.5)])
    label_d, label_t = np.full(4, CAR), np.full(3, CAR)
    cascade = build_stages(load_config("easypoly", {"association.stage2.enabled": False})).associate
    assert cascade.first.threshold[CAR] == 1.235  # easypoly.yaml: Fast-Poly's 1.21, tuned + 0.025
    result = cascade(det, label_d, 4, trk, label_t, lambda: 0.0, 0.0)
    assert sorted_pairs(result.det, result.trk) == [(0, 0), (1, 1)]
    # stage 2 with a wider gate catches the far small pair that stage 1's gate forbids
    wide = {
        "association.stage2.enabled": True,
        "association.stage2.metric": "d_eucl",
        "association.stage2.threshold": 3.0,
        "association.stage2.gate_distance": 5.0,
    }
    cascade = build_stages(load_config("easypoly", wide)).associate
    result = cascade(det, label_d, 4, trk, label_t, lambda: 0.0, 0.0)
    assert sorted_pairs(result.det, result.trk) == [(0, 0), (1, 1), (3, 2)]
    empty = cascade(np.zeros((0, 7)), label_d[:0], 0, trk, label_t, lambda: 0.0, 0.0)
    assert empty.det.size == 0 and empty.trk.size == 0
