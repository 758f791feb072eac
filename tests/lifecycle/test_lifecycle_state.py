"""Births, confirmation, deaths and output: unit tests and frame-by-frame scenarios."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.classes import BUILTIN_CLASSES
from easypoly.lifecycle import (
    LifecycleParams,
    LifeState,
    advance,
    birth,
    deaths,
    output_mask,
    per_track_values,
    predict,
    step,
    update,
)


class Sim:
    """Drives :func:`step` with a fixed id per track, the way the tracker does."""

    def __init__(self, params: LifecycleParams) -> None:
        self.params = params
        self.state = LifeState.empty()
        self.ids = np.zeros(0, np.int64)
        self.next_id = 0
        self.frame = 0

    def run(self, matches: dict[int, float], births: list[float] = ()) -> list[int]:
        """``matches``: track id -> detection score. Returns the ids output this frame."""
        pos = {int(t): i for i, t in enumerate(self.ids)}
        idx = np.array([pos[t] for t in matches], np.int64)
        life = step(
            self.state,
            idx,
            np.array(list(matches.values()), float),
            np.array(births, float),
            self.params,
            self.frame,
        )
        new_ids = np.arange(self.next_id, self.next_id + life.n_births)
        self.next_id += life.n_births
        self.ids = np.concatenate([self.ids[life.keep], new_ids])
        self.state = life.state
        self.frame += 1
        return self.ids[life.output].tolist()


def test_birth_fields():
    s = birth(np.array([0.7, 0.3]))
    assert len(s) == 2 and s.hits.tolist() == [1, 1] and s.misses.tolist() == [0, 0]
    assert s.confirmed.all() and s.score_mean.tolist() == [0.7, 0.3]
    assert not birth([0.5], min_hit=3, frame_index=5).confirmed.any()
    assert birth([0.5], min_hit=3, frame_index=2).confirmed.all()  # warm-up
    assert not birth([0.5], min_hit=3, frame_index=0, warmup=False).confirmed.any()
    assert len(birth(np.zeros(0))) == 0


def test_predict_update_one_frame():
    p = LifecycleParams(decay=0.5, update_mode="parallel")
    s = predict(birth([0.8, 0.6, 0.4]), p)
    assert s.age.tolist() == [1, 1, 1] and s.misses.tolist() == [1, 1, 1]
    np.testing.assert_allclose(s.score, [0.4, 0.3, 0.2])
    u = update(s, np.array([2]), np.array([0.5]), p)
    assert u.misses.tolist() == [1, 1, 0] and u.hits.tolist() == [1, 1, 2]
    np.testing.assert_allclose(u.score, [0.4, 0.3, 0.6])
    np.testing.assert_allclose(u.score_mean, [0.6, 0.45, 0.5])
    with pytest.raises(ValueError, match="1 matched tracks but 2"):
        update(s, np.array([0]), np.array([0.5, 0.5]), p)


def test_deaths_by_age_score_and_tentative():
    p = LifecycleParams(min_hit=2, max_age=3, death_threshold=0.1, death_mode="average")
    state = LifeState(
        hits=np.array([5, 5, 1, 1, 5]),
        misses=np.array([3, 2, 1, 0, 0]),
        age=np.array([9, 9, 1, 0, 9]),
        confirmed=np.array([True, True, False, False, True]),
        score=np.array([0.5, 0.5, 0.5, 0.5, 0.01]),
        score_mean=np.array([0.5, 0.5, 0.5, 0.5, 0.09]),
    )
    assert deaths(state, p).tolist() == [True, False, True, False, True]
    latest = LifecycleParams(min_hit=2, max_age=3, death_threshold=0.1, death_mode="latest")
    # the last track's latest score 0.01 < 0.1 as well; a high mean does not save a low latest
    assert deaths(state.replace(score_mean=np.full(5, 0.9)), latest).tolist()[-1] is True
    assert output_mask(state, LifecycleParams(punish_num=1)).tolist() == [
        False,
        False,
        False,
        False,
        True,
    ]
    # per-track max_age arrays broadcast
    per = LifecycleParams(max_age=np.array([4, 2, 9, 9, 9]), death_threshold=0.0)
    assert deaths(state, per).tolist() == [False, True, True, False, False]


def test_params_validation():
    with pytest.raises(ValueError, match="min_hit"):
        LifecycleParams(min_hit=0)
    with pytest.raises(ValueError, match="max_age"):
        LifecycleParams(max_age=0)
    with pytest.raises(ValueError, match="death mode"):
        LifecycleParams(death_mode="median")


def test_per_track_values():
    labels = np.array([BUILTIN_CLASSES.index("car"), BUILTIN_CLASSES.index("bus")] * 2)
    np.testing.assert_array_equal(
        per_track_values(labels, {"car": 15, "bus": 10}, np.int64), [15, 10, 15, 10]
    )
    with pytest.raises(KeyError, match="'bus'"):
        per_track_values(labels, {"car": 1.0})
    assert per_track_values(np.zeros(0, np.int64), {}).shape == (0,)


# --------------------------------------------------------------------------- scenarios

BASE = dict(decay=0.9, death_threshold=0.0, punish_num=1)


def test_min_hit_one_outputs_births_and_keeps_through_occlusion():
    sim = Sim(LifecycleParams(min_hit=1, max_age=3, **BASE))
    assert sim.run({}, [0.9]) == [0]
    assert sim.run({0: 0.9}) == [0]
    assert sim.run({}) == [0]  # unmatched once: still output (punish_num 1)
    assert sim.run({}) == []  # unmatched twice: alive, not output
    assert sim.run({0: 0.8}) == [0]  # occlusion shorter than max_age keeps the id
    assert sim.run({}) == [0]
    sim.run({})
    assert sim.run({}) == [] and len(sim.state) == 0  # 3 misses = max_age: dead


def test_min_hit_three_tentative_then_confirmed():
    sim = Sim(LifecycleParams(min_hit=3, max_age=5, warmup=False, **BASE))
    assert sim.run({}, [0.9]) == []  # tentative
    assert sim.run({0: 0.9}) == []  # hits 2
    assert sim.run({0: 0.9}) == [0]  # hits 3: confirmed, output from now on
    assert sim.run({}) == [0]
    assert sim.run({0: 0.9}) == [0]


def test_min_hit_tentative_dies_on_first_miss_and_new_id_follows():
    sim = Sim(LifecycleParams(min_hit=2, max_age=5, warmup=False, **BASE))
    sim.run({}, [0.9])
    assert sim.run({}) == [] and len(sim.state) == 0
    sim.run({}, [0.9])
    assert sim.run({1: 0.9}) == [1]  # a fresh id, confirmed at its second hit


def test_warmup_confirms_in_first_frames_only():
    sim = Sim(LifecycleParams(min_hit=2, max_age=5, warmup=True, **BASE))
    assert sim.run({}, [0.9]) == [0]  # frame 0 < min_hit
    assert sim.run({0: 0.9}, [0.8]) == [0, 1]  # frame 1 < min_hit
    assert sim.run({0: 0.9, 1: 0.9}, [0.7]) == [0, 1]  # frame 2: new one is tentative
    assert sim.run({0: 0.9, 1: 0.9, 2: 0.9}) == [0, 1, 2]


def test_punish_num_zero_outputs_only_matched_and_new():
    sim = Sim(LifecycleParams(min_hit=1, max_age=5, decay=0.9, death_threshold=0.0, punish_num=0))
    assert sim.run({}, [0.9, 0.8]) == [0, 1]
    assert sim.run({1: 0.8}) == [1]


def test_score_death_by_average():
    # multiply decay 0.1: average of 0.5, 0.05, 0.005 ... drops below 0.2 at the 2nd miss
    sim = Sim(LifecycleParams(min_hit=1, max_age=100, decay=0.1, death_threshold=0.2))
    sim.run({}, [0.5])
    assert sim.run({}) == [0]  # mean 0.275
    assert sim.run({}) == [] and len(sim.state) == 0  # mean 0.185 < 0.2


def test_score_death_latest_vs_average():
    avg = Sim(LifecycleParams(max_age=100, decay=0.3, death_threshold=0.2, death_mode="average"))
    lat = Sim(LifecycleParams(max_age=100, decay=0.3, death_threshold=0.2, death_mode="latest"))
    for sim in (avg, lat):
        sim.run({}, [0.9])
        sim.run({0: 0.9})
        sim.run({})  # latest 0.3 * 0.99 ~ 0.297
        sim.run({})  # latest ~ 0.089 < 0.2; average still high
    assert len(avg.state) == 1 and len(lat.state) == 0


def test_empty_frames_and_empty_state():
    sim = Sim(LifecycleParams())
    for _ in range(3):
        assert sim.run({}) == []
    life = step(LifeState.empty(), np.zeros(0), np.zeros(0), np.zeros(0), LifecycleParams(), 0)
    assert len(life.state) == 0 and life.keep.shape == (0,) and life.output.shape == (0,)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 4),
    st.integers(1, 6),
    st.lists(st.tuples(st.integers(0, 3), st.integers(0, 2)), min_size=1, max_size=25),
)
def test_random_streams_keep_invariants(min_hit, max_age, frames):
    """Random match patterns: ids unique, dead never return, misses < max_age, output confirmed."""
    params = LifecycleParams(min_hit=min_hit, max_age=max_age, decay=0.8, death_threshold=0.01)
    sim = Sim(params)
    gone: set[int] = set()
    rng = np.random.default_rng(len(frames))
    for n_match, n_birth in frames:
        alive = sim.ids.tolist()
        chosen = rng.permutation(alive)[: min(n_match, len(alive))].tolist()
        before = set(alive)
        out = sim.run({int(t): 0.9 for t in chosen}, [0.9] * n_birth)
        after = set(sim.ids.tolist())
        gone |= before - after
        assert not gone & after
        assert len(after) == len(sim.ids)
        assert set(out) <= after
        assert (sim.state.misses < max_age).all()
        assert sim.state.confirmed[np.isin(sim.ids, out)].all()
        assert (sim.state.hits >= 1).all() and (sim.state.score_mean >= 0).all()


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 10_000),
    st.sampled_from(["multiply", "minus"]),
    st.sampled_from(["detection", "multiply", "parallel"]),
    st.sampled_from(["average", "latest"]),
    st.integers(1, 3),
)
def test_advance_in_place_on_table_columns_equals_predict_update_deaths(
    seed, predict_mode, update_mode, death_mode, min_hit
):
    """advance() on strided int / float table columns (confirmed as 0/1) with per-track params
    gives exactly the state and deaths of predict + update + deaths."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 12))
    state = LifeState(
        hits=rng.integers(1, 5, n),
        misses=rng.integers(0, 3, n),
        age=rng.integers(0, 9, n),
        confirmed=rng.random(n) < 0.6,
        score=rng.random(n),
        score_mean=rng.random(n),
    )
    decay, max_age, thr = rng.uniform(0.1, 0.9, n), rng.integers(1, 4, n), rng.uniform(0, 0.3, n)
    params = LifecycleParams(
        min_hit=min_hit,
        max_age=max_age,
        decay=decay,
        predict_mode=predict_mode,
        update_mode=update_mode,
        death_mode=death_mode,
        death_threshold=thr,
    )
    matched = rng.permutation(n)[: int(rng.integers(0, n + 1))]
    det_scores = rng.random(matched.size)
    expected = update(predict(state, params), matched, det_scores, params)
    expected_dead = deaths(expected, params)

    ints = np.zeros((n, 6), np.int64)  # table-like blocks: the columns are strided views
    floats = np.zeros((n, 3))
    ints[:, 1], ints[:, 2], ints[:, 3] = state.hits, state.misses, state.age
    ints[:, 4] = state.confirmed
    floats[:, 0], floats[:, 2] = state.score, state.score_mean
    base = LifecycleParams(min_hit, 1, 0.5, predict_mode, update_mode, death_mode, 0.0)
    cols = (ints[:, 1], ints[:, 2], ints[:, 3], ints[:, 4], floats[:, 0], floats[:, 2])
    dead = advance(
        *cols, matched, det_scores, base, decay=decay, max_age=max_age, death_threshold=thr
    )
    np.testing.assert_array_equal(dead, expected_dead)
    got = LifeState(cols[0], cols[1], cols[2], cols[3] != 0, cols[4], cols[5])
    for name in ("hits", "misses", "age", "confirmed", "score", "score_mean"):
        np.testing.assert_array_equal(getattr(got, name), getattr(expected, name), err_msg=name)
