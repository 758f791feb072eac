"""``tentative_death``: an unconfirmed track dies at its first miss, or (AB3DMOT) by max_age."""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.config import load_config
from easypoly.lifecycle import LifecycleParams, LifeState, birth, deaths, output_mask, step


def _frames(params: LifecycleParams, matched_frames: list[bool]) -> list[tuple[bool, bool]]:
    """One track born at frame 0 (warm-up off), matched where ``matched_frames`` says; per
    later frame: (alive, output)."""
    state = birth(np.array([0.9]), params.min_hit, frame_index=5, warmup=params.warmup)
    out = []
    for frame, hit in enumerate(matched_frames, start=6):
        if len(state) == 0:
            out.append((False, False))
            continue
        matched = np.array([0] if hit else [], np.int64)
        life = step(state, matched, np.full(matched.size, 0.9), np.zeros(0), params, frame)
        state = life.state
        out.append((bool(life.keep[0]), bool(life.output[0]) if len(state) else False))
    return out


def test_tentative_track_survives_misses_until_max_age():
    # min_hit 3, max_age 2: hit, miss, hit -> the third hit confirms it (AB3DMOT's hits count)
    kw = dict(min_hit=3, max_age=2, death_threshold=-np.inf, punish_num=1, warmup=False)
    ab = LifecycleParams(tentative_death="max_age", **kw)
    assert _frames(ab, [True, False, True, True]) == [
        (True, False), (True, False), (True, True), (True, True)
    ]  # fmt: skip
    assert _frames(ab, [False, False]) == [(True, False), (False, False)]  # dies at max_age
    first = LifecycleParams(**kw)  # default: dies at its first miss
    assert first.tentative_death == "first_miss"
    assert _frames(first, [True, False, True]) == [(True, False), (False, False), (False, False)]


def test_deaths_matches_advance():
    state = LifeState(
        hits=np.array([1, 1, 4]),
        misses=np.array([1, 2, 1]),
        age=np.array([3, 3, 5]),
        confirmed=np.array([False, False, True]),
        score=np.full(3, 0.5),
        score_mean=np.full(3, 0.5),
    )
    for mode, expected in (("first_miss", [True, True, False]), ("max_age", [False, True, False])):
        params = LifecycleParams(min_hit=3, max_age=2, death_threshold=0.0, tentative_death=mode)
        np.testing.assert_array_equal(deaths(state, params), expected)
        assert not output_mask(state, params)[:2].any()


def test_config_field_and_validation():
    assert load_config("easypoly").lifecycle.params("car").tentative_death == "first_miss"
    assert load_config("kitti").lifecycle.params("car").tentative_death == "max_age"  # AB3DMOT's
    cfg = load_config("easypoly", {"lifecycle.tentative_death": "max_age"})
    assert cfg.lifecycle.params("pedestrian").tentative_death == "max_age"
    with pytest.raises(ValueError, match="tentative death"):
        LifecycleParams(tentative_death="never")
