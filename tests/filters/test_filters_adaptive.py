"""Adaptive R/Q (DMM) and the TrackFilter that composes them with predict/update."""

import numpy as np
import pytest

from easypoly.filters import AdaptiveNoise, TrackFilter, predict, update
from easypoly.motion import CTRA, CV, Bicycle


def test_r_rule_table():
    an = AdaptiveNoise()
    res = np.zeros((6, 5))
    res[:, 0] = [0.0, 0.99, 1.0, 3.0, 5.0, 5.01]
    got = an.adapt_r(np.ones(6), res)
    np.testing.assert_allclose(got, [0.9, 0.9, 1.0, 1.0, 1.0, 1.1])
    # the norm is Euclidean over all components: (0.6, 0.6, 0.6) has norm 1.04 -> unchanged
    assert an.adapt_r(np.ones(1), np.array([[0.6, 0.6, 0.6]]))[0] == 1.0


def test_q_rule_table():
    an = AdaptiveNoise()
    got = an.adapt_q(np.full(5, 2.0), np.array([0.5, 1.0, 5.0, 10.0, 12.0]))
    np.testing.assert_allclose(got, [1.8, 2.0, 2.0, 2.0, 2.2])


def test_custom_factors_and_thresholds():
    an = AdaptiveNoise(r_decrease=0.5, r_increase=2.0, r_low=0.1, r_high=0.2, q_low=3.0)
    got = an.adapt_r(np.ones(3), np.array([[0.05], [0.15], [0.3]]))
    np.testing.assert_allclose(got, [0.5, 1.0, 2.0])
    np.testing.assert_allclose(an.adapt_q(np.ones(1), np.array([2.0])), [0.9])


def test_scales_are_clamped():
    an = AdaptiveNoise()
    s = np.ones(2)
    for _ in range(200):
        s = an.adapt_q(s, np.array([0.0, 50.0]))
    np.testing.assert_allclose(s, [0.1, 10.0])
    free = AdaptiveNoise(scale_min=None, scale_max=None)
    s = np.ones(2)
    for _ in range(50):
        s = free.adapt_q(s, np.array([0.0, 50.0]))
    np.testing.assert_allclose(s, [0.9**50, 1.1**50])
    upper_only = AdaptiveNoise(scale_min=None, scale_max=2.0)
    np.testing.assert_allclose(
        upper_only.adapt_q(np.array([0.05, 1.9]), np.array([0, 50.0])), [0.045, 2.0]
    )


def test_factors_that_do_not_accumulate_scale_the_configured_noise():
    an = AdaptiveNoise(accumulate=False)
    s = np.ones(3)
    for _ in range(20):
        s = an.adapt_q(s, np.array([0.0, 5.0, 50.0]))
    np.testing.assert_allclose(s, [0.9, 1.0, 1.1])
    res = np.zeros((3, 5))
    res[:, 0] = [0.5, 3.0, 6.0]
    np.testing.assert_allclose(an.adapt_r(np.array([0.2, 0.9, 4.0]), res), [0.9, 1.0, 1.1])


def _group(model, n=3):
    b = np.zeros((n, 7))
    b[:, 0] = np.arange(n) * 10.0
    b[:, 3:6] = [1.8, 4.5, 1.6]
    b[:, 6] = 0.3
    v = np.array([0.2, 5.0, 15.0])[:n, None] * np.array([[np.cos(0.3), np.sin(0.3)]])
    return b, v


def test_track_filter_q_uses_real_speed():
    model = CTRA()
    tf = TrackFilter(model, use_numba=False)
    b, v = _group(model)
    x, P, qs, rs = tf.init(b, v)
    np.testing.assert_array_equal(qs, 1.0)
    speed = model.speed(x)
    xp, Pp, qs2 = tf.predict(x, P, 0.5, qs)
    np.testing.assert_allclose(qs2, [0.9, 1.0, 1.1])
    assert speed[0] < 1.0 and speed[2] > 10.0
    wx, wP = predict(model, x, P, 0.5, q_scale=qs2)
    np.testing.assert_array_equal(xp, wx)
    np.testing.assert_array_equal(Pp, wP)


def test_track_filter_update_adapts_r_then_uses_it():
    model = CV()
    tf = TrackFilter(model, flip_heading=False, use_numba=False)
    b, v = _group(model)
    x, P, qs, rs = tf.init(b, v)
    z = model.h(x) + np.array([[0.1, 0, 0, 0, 0], [3.0, 0, 0, 0, 0], [8.0, 0, 0, 0, 0]])
    score = np.array([0.9, 0.5, 0.3])
    (xn, Pn, r), rs2 = tf.update(x, P, z, score, rs)
    np.testing.assert_allclose(rs2, [0.9, 1.0, 1.1])
    want = update(model, x, P, z, weight=score, r_scale=rs2)
    np.testing.assert_array_equal(xn, want.x)
    np.testing.assert_array_equal(Pn, want.P)
    np.testing.assert_array_equal(r, want.residual)


@pytest.mark.parametrize("use_numba", [False, True])
def test_track_filter_clips_dmm_weight_to_unit_interval(use_numba):
    """Raw logits (scores outside [0, 1]) weigh like 0 and 1, never over-correct."""
    model = CV()
    tf = TrackFilter(model, adaptive=None, flip_heading=False, use_numba=use_numba)
    b, v = _group(model)
    x, P, qs, rs = tf.init(b, v)
    z = model.h(x) + 0.5
    (x_raw, P_raw, _), _ = tf.update(x, P, z, np.array([7.5, -2.0, 0.4]), rs)
    (x_unit, P_unit, _), _ = tf.update(x, P, z, np.array([1.0, 0.0, 0.4]), rs)
    np.testing.assert_array_equal(x_raw, x_unit)
    np.testing.assert_array_equal(P_raw, P_unit)
    np.testing.assert_allclose(x_raw[1], x[1], atol=1e-12)  # weight 0: the state is unchanged


def test_track_filter_switches():
    model = Bicycle()
    b, v = _group(model)
    L = b[:, 4]
    plain = TrackFilter(
        model, confidence_weighting=False, adaptive=None, flip_heading=False, use_numba=False
    )
    x, P, qs, rs = plain.init(b, v)
    xp, Pp, qs2 = plain.predict(x, P, 0.5, qs, L)
    np.testing.assert_array_equal(qs2, qs)
    wx, wP = predict(model, x, P, 0.5, length=L)
    np.testing.assert_array_equal(xp, wx)
    z = model.h(xp, L) + 0.3
    (xn, Pn, r), rs2 = plain.update(xp, Pp, z, np.full(3, 0.2), rs, length=L)
    np.testing.assert_array_equal(rs2, rs)
    want = update(model, xp, Pp, z, length=L)
    np.testing.assert_array_equal(xn, want.x)
    np.testing.assert_array_equal(Pn, want.P)


@pytest.mark.parametrize("use_numba", [False, True])
@pytest.mark.parametrize("model", [CV(), CTRA(), Bicycle()])
def test_long_run_bounded(model, use_numba):
    """500 noisy steps: finite state, PSD covariance, clamped scales, on the truth."""
    rng = np.random.default_rng(5)
    tf = TrackFilter(model, use_numba=use_numba)
    b, v = _group(model)
    L = b[:, 4]
    x, P, qs, rs = tf.init(b, v)
    truth = b.copy()
    for _ in range(500):
        x, P, qs = tf.predict(x, P, 0.5, qs, L)
        truth[:, :2] += 0.5 * v
        z = model.measurement(truth, v) + rng.normal(scale=0.2, size=(3, model.meas_dim))
        (x, P, _), rs = tf.update(x, P, z, rng.uniform(0.1, 1.0, 3), rs, length=L)
    assert np.all(np.isfinite(x)) and np.linalg.eigvalsh(P).min() > 0
    assert np.all((qs >= 0.1) & (qs <= 10)) and np.all((rs >= 0.1) & (rs <= 10))
    np.testing.assert_allclose(model.center(x, L), truth[:, :2], atol=1.5)
    np.testing.assert_allclose(model.velocity(x), v, atol=1.5)


def test_adaptive_noise_validation():
    with pytest.raises(ValueError):
        AdaptiveNoise(r_decrease=0.0)
    with pytest.raises(ValueError):
        AdaptiveNoise(q_low=20.0)
    with pytest.raises(ValueError):
        AdaptiveNoise(scale_min=5.0, scale_max=1.0)
    with pytest.raises(ValueError):
        AdaptiveNoise(scale_min=0.0)


def test_weight_floor_mixes_the_score_with_one():
    """w = floor + (1 - floor) * score: floor 0 is the paper's weighting, floor 1 none."""
    model = CV()
    b, v = _group(model)
    for floor, score in ((0.0, 0.3), (0.5, 0.3), (1.0, 0.3)):
        tf = TrackFilter(model, adaptive=None, weight_floor=floor, use_numba=False)
        x, P, _, rs = tf.init(b, v)
        z = model.h(x) + 0.7
        (got, _, _), _ = tf.update(x, P, z, np.full(3, score), rs)
        want = update(model, x, P, z, weight=np.full(3, floor + (1 - floor) * score)).x
        np.testing.assert_allclose(got, want, atol=1e-12)
    with pytest.raises(ValueError, match="weight_floor"):
        TrackFilter(model, weight_floor=1.5)
