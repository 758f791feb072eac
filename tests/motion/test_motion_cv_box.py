"""CVBox: constant velocity in 3D with the box size in the state (AB3DMOT's Kalman filter)."""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.filters import TrackFilter
from easypoly.motion import CVBox, make_model

BOX = np.array([[1.0, 2.0, 0.8, 1.7, 4.2, 1.6, 0.3], [-5.0, 3.0, -0.2, 0.6, 0.9, 1.8, -2.0]])


def test_state_measurement_and_box_size():
    model = make_model("cv_box", measure_velocity=False, z_ref_offset=0.5)
    assert isinstance(model, CVBox) and model.filters_box and model.state_dim == 10
    x, P = model.init_state(BOX)
    bottom = BOX[:, 2] - 0.5 * BOX[:, 5]
    np.testing.assert_allclose(
        x[:, [0, 1, 4, 5, 7, 8, 9]], np.c_[BOX[:, [0, 1, 6]], bottom, BOX[:, 3:6]]
    )
    np.testing.assert_allclose(x[:, [2, 3, 6]], 0.0)
    np.testing.assert_allclose(model.box_size(x), BOX[:, 2:6])  # z back at the centre
    z = model.measurement(BOX)
    assert model.meas_names == ("x", "y", "z", "w", "l", "h", "yaw") and z.shape == (2, 7)
    np.testing.assert_allclose(model.h(x), z)  # a new track predicts its own detection
    assert model.yaw_meas_index == 6
    with_vel = make_model("cv_box")
    assert with_vel.meas_names == ("x", "y", "vx", "vy", "z", "w", "l", "h", "yaw")
    np.testing.assert_allclose(with_vel.measurement(BOX, np.ones((2, 2)))[:, 2:4], 1.0)


def test_motion_and_default_noise():
    model = CVBox(measure_velocity=False)
    x, _ = model.init_state(BOX)
    x[:, [2, 3, 6]] = [[1.0, -2.0, 0.5], [0.0, 0.0, 0.0]]
    xp = model.f(x, 0.5)
    np.testing.assert_allclose(xp[0, [0, 1, 5]], [1.5, 1.0, 0.8 + 0.25])
    np.testing.assert_allclose(xp[:, 7:], x[:, 7:])  # sizes do not move
    Q = model.Q(x, 0.1)
    assert Q.shape == (2, 10, 10) and np.all(np.linalg.eigvalsh(Q[0]) >= -1e-15)
    assert model.R.shape == (7, 7) and model.R[3, 3] == pytest.approx(model.size_std**2)


def test_fixed_noise_needs_a_size_variance():
    with pytest.raises(ValueError, match="missing size"):
        CVBox(q_fixed={"pos": 1, "vel": 1, "yaw": 1})
    model = CVBox(measure_velocity=False, r_fixed={"pos": 1, "yaw": 2, "size": 3})
    np.testing.assert_allclose(np.diag(model.R), [1, 1, 1, 3, 3, 3, 2])


def _ab3dmot_kf(z_seq):
    """A 10-state filter in AB3DMOT's own units and order (x, y, z, theta, l, w, h, then
    velocities in m per frame; F with unit steps, filterpy's R = I, Q = I with 0.01 on the
    velocities, P0 = 10 I with 1e4 on the velocities); returns the posteriors' boxes."""
    F = np.eye(10)
    F[0, 7] = F[1, 8] = F[2, 9] = 1.0
    H = np.eye(7, 10)
    Q = np.eye(10)
    Q[7:, 7:] *= 0.01
    P = 10.0 * np.eye(10)
    P[7:, 7:] *= 1000.0
    x = np.zeros(10)
    x[:7] = z_seq[0]
    out = [x[:7].copy()]
    for z in z_seq[1:]:
        x, P = F @ x, F @ P @ F.T + Q
        if z is not None:
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + np.eye(7))
            x, P = x + K @ (z - H @ x), (np.eye(10) - K @ H) @ P
        out.append(x[:7].copy())
    return np.array(out)


def test_ab3dmot_noise_in_our_units_is_its_filter():
    """The ab3dmot preset's noise (velocity variances x 100 for m/s at 10 Hz) gives AB3DMOT's
    filter exactly, missed frames included (its z is the bottom: z_ref_offset 0.5)."""
    rng = np.random.default_rng(0)
    n = 8
    truth = np.c_[np.arange(n) * 1.2, np.arange(n) * -0.4, 0.9 + 0.05 * np.arange(n)]
    box7 = np.tile([0.0, 0.0, 0.0, 1.8, 4.3, 1.6, 0.2], (n, 1))
    box7[:, :3] = truth
    box7 += rng.normal(0.0, 0.1, box7.shape)
    seen = [True, True, True, False, True, False, False, True]
    # AB3DMOT's order: x, y, z (bottom), theta, l, w, h
    ours_to_ab = np.c_[box7[:, :2], box7[:, 2] - box7[:, 5] / 2, box7[:, 6], box7[:, [4, 3, 5]]]
    ref = _ab3dmot_kf([z if s else None for z, s in zip(ours_to_ab, seen, strict=True)])
    model = CVBox(
        measure_velocity=False,
        q_fixed={"pos": 1, "vel": 1, "yaw": 1, "size": 1},
        r_fixed={"pos": 1, "yaw": 1, "size": 1},
        p0_fixed={"pos": 10, "vel": 1e6, "yaw": 10, "size": 10},
        z_ref_offset=0.5,
    )
    tf = TrackFilter(model, confidence_weighting=False, adaptive=None, flip_heading=True)
    x, P, q, r = tf.init(box7[:1])
    got = [x[0].copy()]
    for k in range(1, n):
        x, P, q = tf.predict(x, P, 0.1, q)
        if seen[k]:
            result, r = tf.update(x, P, model.measurement(box7[k : k + 1]), np.ones(1), r)
            x, P = result.x, result.P
        got.append(x[0].copy())
    got = np.array(got)
    np.testing.assert_allclose(got[:, [0, 1, 5, 4, 8, 7, 9]], ref, atol=1e-9)
