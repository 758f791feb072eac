"""Batched constant-velocity RTS smoother against filterpy, noise reduction, angle unwrapping."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from easypoly.offline import rts_constant_velocity, unwrap_masked


def filterpy_rts(z, valid, times, accel_noise, meas_std, rate_prior_std, rate_prior):
    """One row smoothed by filterpy: the same prior at step 0, then batch_filter + rts_smoother
    with per-step F and continuous white-acceleration Q."""
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[meas_std**2]])
    x0 = np.array([z[0], rate_prior])
    p0 = np.diag([meas_std**2, rate_prior_std**2])
    kf.x, kf.P = x0.copy(), p0.copy()
    fs, qs = [np.eye(2)], [np.zeros((2, 2))]
    for dt in np.diff(times):
        fs.append(np.array([[1.0, dt], [0.0, 1.0]]))
        qs.append(accel_noise**2 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]))
    zs = [np.array([v]) if ok else None for v, ok in zip(z[1:], valid[1:], strict=True)]
    means, covs, _, _ = kf.batch_filter(zs, Fs=fs[1:], Qs=qs[1:])
    xs = np.concatenate([x0[None, :, None], means.reshape(-1, 2, 1)])
    ps = np.concatenate([p0[None], covs])
    smoothed, _, _, _ = kf.rts_smoother(xs, ps, Fs=fs, Qs=qs)
    return smoothed[:, 0, 0], smoothed[:, 1, 0]


def random_rows(rng, k, length):
    times = np.cumsum(rng.uniform(0.05, 0.6, (k, length)), axis=1)
    z = 2.0 + 3.0 * times + rng.normal(0.0, 0.3, (k, length))
    valid = rng.random((k, length)) < 0.7
    valid[:, 0] = True
    return z, valid, times


def test_equals_filterpy_row_by_row_with_varying_dt_missing_steps_and_padding():
    rng = np.random.default_rng(0)
    z, valid, times = random_rows(rng, 5, 14)
    accel = rng.uniform(0.3, 3.0, 5)
    r = rng.uniform(0.1, 0.5, 5)
    prior = rng.uniform(1.0, 20.0, 5)
    start_rate = rng.normal(0.0, 3.0, 5)
    length = np.array([14, 9, 1, 5, 14])
    pad = np.arange(14) >= length[:, None]
    times = np.where(pad, times[np.arange(5), length - 1][:, None], times)  # padding repeats
    pos, rate = rts_constant_velocity(z, valid & ~pad, times, accel, r, prior, length, start_rate)
    for i in range(5):
        n = length[i]
        ref_pos, ref_rate = filterpy_rts(z[i, :n], valid[i, :n], times[i, :n], accel[i], r[i],
                                         prior[i], start_rate[i])  # fmt: skip
        np.testing.assert_allclose(pos[i, :n], ref_pos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rate[i, :n], ref_rate, rtol=0, atol=1e-9)


def test_single_step_and_all_missing_after_the_first():
    pos, rate = rts_constant_velocity(
        np.array([[4.0], [1.0]]), np.ones((2, 1), bool), np.zeros((2, 1)), [1.0, 1.0],
        [0.2, 0.2], 5.0,
    )  # fmt: skip
    assert pos.tolist() == [[4.0], [1.0]] and rate.tolist() == [[0.0], [0.0]]
    valid = np.array([[True, False, False]])
    pos, rate = rts_constant_velocity(
        np.array([[4.0, 9.0, 9.0]]), valid, np.array([[0.0, 0.5, 1.0]]), [1.0], [0.2], 5.0
    )
    assert pos.tolist() == [[4.0, 4.0, 4.0]] and rate.tolist() == [[0.0, 0.0, 0.0]]


def test_smoothing_reduces_the_error_of_a_noisy_straight_line():
    rng = np.random.default_rng(1)
    times = np.cumsum(rng.uniform(0.4, 0.6, (50, 30)), axis=1)
    truth = 5.0 - 8.0 * times
    z = truth + rng.normal(0.0, 0.4, truth.shape)
    pos, rate = rts_constant_velocity(z, np.ones(z.shape, bool), times, np.full(50, 0.5),
                                      np.full(50, 0.4), 20.0)  # fmt: skip
    raw = np.sqrt(np.mean((z - truth) ** 2))
    smooth = np.sqrt(np.mean((pos - truth) ** 2))
    assert smooth < 0.5 * raw, (smooth, raw)
    assert abs(np.median(rate[:, 5:-5]) + 8.0) < 0.1


def test_needs_a_measurement_at_the_first_step():
    with pytest.raises(ValueError, match="first step"):
        rts_constant_velocity(np.zeros((1, 2)), np.array([[False, True]]), np.array([[0, 1.0]]),
                              [1.0], [1.0], 1.0)  # fmt: skip


def test_unwrap_across_pi_through_missing_entries():
    angle = np.array([[3.0, -3.1, 9.0, 3.05, -3.0], [0.1, 0.2, -0.1, 0.0, 0.3]])
    valid = np.array([[True, True, False, True, True], [True, True, True, False, True]])
    out = unwrap_masked(angle, valid)
    two_pi = 2.0 * np.pi
    np.testing.assert_allclose(out[0], [3.0, two_pi - 3.1, two_pi - 3.1, 3.05, two_pi - 3.0])
    np.testing.assert_allclose(out[1], [0.1, 0.2, -0.1, -0.1, 0.3])
