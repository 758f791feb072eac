"""Batched LKF/EKF: parity with filterpy, the DMM weighted update, heading handling, PSD."""

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.boxes import wrap_angle
from easypoly.filters import gain_update, innovation, predict, update
from easypoly.motion import CA, CTRA, CV, Bicycle


def _tracks(model, n=5, seed=0):
    rng = np.random.default_rng(seed)
    b = np.zeros((n, 7))
    b[:, :2] = rng.normal(scale=10, size=(n, 2))
    b[:, 3:6] = rng.uniform(1, 5, size=(n, 3))
    b[:, 6] = rng.uniform(-3, 3, size=n)
    v = rng.normal(scale=4, size=(n, 2))
    x, P = model.init_state(b, v)
    return x, P, b, v, rng


def _measure(model, x, rng, length=None):
    z = model.h(x, length)
    return z + rng.normal(scale=0.3, size=z.shape)


def test_lkf_parity_with_filterpy():
    model = CV()
    x, P, b, v, rng = _tracks(model)
    n = len(x)
    kfs = []
    for i in range(n):
        kf = KalmanFilter(dim_x=5, dim_z=5)
        kf.x, kf.P, kf.R = x[i].copy(), P[i].copy(), model.R
        kf.H = model.H(x)
        kfs.append(kf)
    for step in range(6):
        dt = 0.5 if step % 2 else 0.1
        F, Q = model.F(x, dt), model.Q(x, dt)
        x, P = predict(model, x, P, dt)
        z = _measure(model, x, rng)
        z[:, 4] = x[:, 4] + rng.normal(scale=0.1, size=n)  # keep yaw residuals small
        x, P, _ = update(model, x, P, z)
        for i, kf in enumerate(kfs):
            kf.F, kf.Q = F[i], Q[i]
            kf.predict()
            kf.update(z[i])
            np.testing.assert_allclose(x[i], kf.x, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(P[i], kf.P, rtol=1e-10, atol=1e-12)


class _EKF(ExtendedKalmanFilter):
    """filterpy's EKF with a non-linear state transition."""

    def __init__(self, model, length):
        super().__init__(dim_x=model.state_dim, dim_z=model.meas_dim)
        self.model, self.length, self.dt = model, length, 0.5

    def predict_x(self, u=0):
        self.x = self.model.f(self.x[None], self.dt, self.length)[0]


@pytest.mark.parametrize("model", [CTRA(), Bicycle(), CTRA(measure_velocity=False)])
def test_ekf_parity_with_filterpy(model):
    x, P, b, v, rng = _tracks(model, n=4, seed=1)
    x[:, 5] = rng.uniform(-0.3, 0.3, size=len(x))
    length = b[:, 4]
    ekfs = []
    for i in range(len(x)):
        ekf = _EKF(model, length[i : i + 1])
        ekf.x, ekf.P, ekf.R = x[i].copy(), P[i].copy(), model.R
        ekfs.append(ekf)
    yaw = model.yaw_meas_index

    def residual(a, b):
        r = a - b
        r[yaw] = wrap_angle(r[yaw])
        return r

    for step in range(6):
        dt = [0.5, 0.2, 1.0][step % 3]
        F, Q = model.F(x, dt, length), model.Q(x, dt, length)
        x, P = predict(model, x, P, dt, length=length)
        z = _measure(model, x, rng, length)
        x, P, _ = update(model, x, P, z, length=length)
        for i, ekf in enumerate(ekfs):
            ekf.F, ekf.Q, ekf.dt = F[i], Q[i], dt
            ekf.predict()
            li = length[i : i + 1]
            ekf.update(
                z[i],
                HJacobian=lambda s, li=li: model.H(s[None], li)[0],
                Hx=lambda s, li=li: model.h(s[None], li)[0],
                residual=residual,
            )
            ekf.x[4] = wrap_angle(ekf.x[4])
            np.testing.assert_allclose(x[i], ekf.x, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(P[i], ekf.P, rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("model", [CV(), CTRA(), Bicycle()])
def test_dmm_weighted_update_formulas(model):
    x, P, b, v, rng = _tracks(model, n=6, seed=2)
    w = np.array([0.0, 0.1, 0.35, 0.7, 0.99, 1.0])
    L = b[:, 4]
    z = _measure(model, x, rng, L)
    R = model.R
    xn, Pn, r = update(model, x, P, z, weight=w, length=L)
    H = np.broadcast_to(model.H(x, L), (len(x), model.meas_dim, model.state_dim))
    for i in range(len(x)):
        Hi = H[i]
        K = P[i] @ Hi.T @ np.linalg.inv(Hi @ P[i] @ Hi.T + R)
        A = np.eye(model.state_dim) - w[i] * K @ Hi
        want_x = x[i] + w[i] * K @ r[i]
        want_x[model.yaw_index] = wrap_angle(want_x[model.yaw_index])
        want_P = A @ P[i] @ A.T + w[i] ** 2 * K @ R @ K.T
        np.testing.assert_allclose(xn[i], want_x, atol=1e-10)
        np.testing.assert_allclose(Pn[i], want_P, atol=1e-10)
    # w = 0 leaves the track untouched; w = 1 is the standard update
    np.testing.assert_allclose(xn[0], x[0], atol=1e-12)
    np.testing.assert_allclose(Pn[0], P[0], atol=1e-12)
    x1, P1, _ = update(model, x, P, z, length=L)
    np.testing.assert_allclose(xn[-1], x1[-1], atol=1e-12)
    np.testing.assert_allclose(Pn[-1], P1[-1], atol=1e-12)


def test_weighting_shrinks_the_correction():
    model = CV()
    x, P, b, v, rng = _tracks(model, n=1)
    z = model.h(x) + np.array([[2.0, -1.0, 0.5, 0.5, 0.1]])
    steps = [update(model, x, P, z, weight=np.array([w])).x - x for w in (0.2, 0.5, 1.0)]
    norms = [np.linalg.norm(s) for s in steps]
    assert norms[0] < norms[1] < norms[2]
    np.testing.assert_allclose(steps[0], 0.2 * steps[2], atol=1e-12)


def test_noise_forms_are_equivalent():
    model = CTRA()
    x, P, b, v, rng = _tracks(model, n=3)
    z = _measure(model, x, rng)
    s = np.array([0.5, 1.0, 3.0])
    a = update(model, x, P, z, r_scale=s)
    bb = update(model, x, P, z, R=model.R[None] * s[:, None, None])
    for u, w in zip(a, bb, strict=True):
        np.testing.assert_allclose(u, w)
    qa = predict(model, x, P, 0.5, q_scale=s)[1]
    q1 = predict(model, x, P, 0.5)[1]
    Q = model.Q(x, 0.5)
    np.testing.assert_allclose(qa - q1, (s[:, None, None] - 1) * Q, atol=1e-12)


def test_inputs_not_modified():
    model = Bicycle()
    x, P, b, v, rng = _tracks(model)
    L = b[:, 4]
    z = _measure(model, x, rng, L)
    copies = [a.copy() for a in (x, P, z)]
    xp, Pp = predict(model, x, P, 0.5, length=L)
    update(model, xp, Pp, z, weight=np.full(len(x), 0.5), flip_heading=True, length=L)
    for a, c in zip((x, P, z), copies, strict=True):
        np.testing.assert_array_equal(a, c)


def test_yaw_residual_wrapped_and_flip():
    model = CV()
    x = np.array([[0, 0, 1.0, 0, 3.1], [0, 0, 1.0, 0, 0.2], [0, 0, 1.0, 0, 0.2]])
    z = np.array([[0, 0, 1.0, 0, -3.1], [0, 0, 1.0, 0, 0.2 + np.pi - 0.05], [0, 0, 1, 0, 1.0]])
    r, _ = innovation(model, x, z)
    np.testing.assert_allclose(r[:, 4], [2 * np.pi - 6.2, np.pi - 0.05, 0.8], atol=1e-12)
    r, _ = innovation(model, x, z, flip_heading=True)
    np.testing.assert_allclose(r[:, 4], [2 * np.pi - 6.2, -0.05, 0.8], atol=1e-12)
    P = np.broadcast_to(np.eye(5), (3, 5, 5)).copy()
    xn = update(model, x, P, z, flip_heading=True).x
    assert abs(xn[1, 4] - 0.2) < 0.05  # pulled towards 0.15, not turned round
    assert np.all((xn[:, 4] >= -np.pi) & (xn[:, 4] < np.pi))
    xn = update(model, x, P, z).x
    assert xn[1, 4] > 1.0  # without the flip, the heading swings towards the flipped box


def test_per_track_dt_matches_individual_predictions():
    model = CTRA()
    x, P, b, v, rng = _tracks(model, n=4)
    dts = np.array([0.05, 0.5, 1.0, 2.0])
    xa, Pa = predict(model, x, P, dts)
    for i in range(4):
        xi, Pi = predict(model, x[i : i + 1], P[i : i + 1], dts[i])
        np.testing.assert_allclose(xa[i], xi[0])
        np.testing.assert_allclose(Pa[i], Pi[0])


def test_empty_batches():
    for model in (CV(), CA(), CTRA(), Bicycle()):
        x, P = model.init_state(np.zeros((0, 7)), np.zeros((0, 2)))
        x, P = predict(model, x, P, 0.5, length=np.zeros(0))
        z = np.zeros((0, model.meas_dim))
        res = update(model, x, P, z, weight=np.zeros(0), length=np.zeros(0))
        assert res.x.shape == (0, model.state_dim) and res.residual.shape == (0, model.meas_dim)


def test_gain_update_matches_update():
    model = CA()
    x, P, b, v, rng = _tracks(model)
    z = _measure(model, x, rng)
    r, H = innovation(model, x, z)
    xa, Pa = gain_update(model, x, P, r, H, model.R)
    xb, Pb, rb = update(model, x, P, z)
    np.testing.assert_array_equal(xa, xb)
    np.testing.assert_array_equal(Pa, Pb)
    np.testing.assert_array_equal(r, rb)


finite = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(
    st.sampled_from(["cv", "ca", "ctra", "bicycle"]),
    st.integers(0, 2**31 - 1),
    st.lists(
        st.tuples(st.floats(0.0, 2.0, **finite), st.floats(0.0, 1.0, **finite)),
        min_size=1,
        max_size=12,
    ),
)
def test_covariance_stays_symmetric_psd(name, seed, steps):
    model = {"cv": CV(), "ca": CA(), "ctra": CTRA(), "bicycle": Bicycle()}[name]
    x, P, b, v, rng = _tracks(model, n=3, seed=seed)
    length = b[:, 4]
    for dt, w in steps:
        x, P = predict(model, x, P, dt, q_scale=rng.uniform(0.1, 10, 3), length=length)
        z = model.h(x, length)
        z = z + rng.normal(scale=rng.uniform(0.01, 3.0), size=(3, model.meas_dim))
        R = model.R * rng.uniform(0.1, 10)
        x, P, _ = update(
            model, x, P, z, R=R, weight=np.full(3, w), flip_heading=True, length=length
        )
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(P))
        np.testing.assert_array_equal(P, P.transpose(0, 2, 1))
        scale = np.abs(P).max()
        assert np.linalg.eigvalsh(P).min() >= -1e-9 * scale
