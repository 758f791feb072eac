"""Motion models: shapes, registry, physics against numerical integration, velocity output."""

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from easypoly.errors import InputError
from easypoly.motion import CA, CTRA, CV, MOTION_MODELS, Bicycle, arc_integrals, make_model

MODELS = [CV(), CA(), CTRA(), Bicycle(), CV(measure_velocity=False), CTRA(measure_velocity=False)]
IDS = ["cv", "ca", "ctra", "bicycle", "cv-novel", "ctra-novel"]


def boxes(n=4, seed=0):
    rng = np.random.default_rng(seed)
    b = np.zeros((n, 7))
    b[:, :2] = rng.normal(scale=20, size=(n, 2))
    b[:, 2] = rng.normal(size=n)
    b[:, 3:6] = rng.uniform(0.5, 5, size=(n, 3))
    b[:, 6] = rng.uniform(-np.pi, np.pi, size=n)
    return b, rng.normal(scale=5, size=(n, 2))


def test_registry():
    assert set(MOTION_MODELS) == {"cv", "ca", "cv_box", "ctra", "bicycle"}
    assert isinstance(make_model("CTRA", jerk_std=1.0), CTRA)
    assert make_model("bicycle", wheelbase_ratio=0.8, rear_ratio=0.5).rear_ratio == 0.5
    with pytest.raises(InputError, match="unknown motion model"):
        make_model("ukf")
    with pytest.raises(ValueError):
        Bicycle(rear_ratio=1.0)


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_shapes_and_dt_forms(model):
    b, v = boxes()
    n, S, M = len(b), model.state_dim, model.meas_dim
    x, P = model.init_state(b, v)
    assert x.shape == (n, S) and P.shape == (n, S, S)
    assert np.allclose(P, P.transpose(0, 2, 1)) and np.all(np.linalg.eigvalsh(P) > 0)
    L = b[:, 4]
    xs, F = model.f_and_F(x, 0.5, L)
    xv, Fv = model.f_and_F(x, np.full(n, 0.5), L)
    assert xs.shape == (n, S) and F.shape == (n, S, S)
    np.testing.assert_array_equal(xs, xv)
    np.testing.assert_array_equal(F, Fv)
    np.testing.assert_array_equal(model.f(x, 0.5, L), xs)
    np.testing.assert_array_equal(model.F(x, 0.5, L), F)
    # per-track dt == each track predicted alone
    dts = np.array([0.1, 0.5, 1.0, 0.0])
    xd = model.f(x, dts, L)
    for i in range(n):
        np.testing.assert_allclose(xd[i], model.f(x[i : i + 1], dts[i], L[i : i + 1])[0])
    np.testing.assert_allclose(model.f(x, 0.0, L), x, atol=1e-12)
    z = model.h(x, L)
    assert z.shape == (n, M) and model.R.shape == (M, M)
    assert np.shape(model.H(x, L))[-2:] == (M, S)
    assert model.measurement(b, v).shape == (n, M)
    assert model.center(x, L).shape == (n, 2) and model.yaw(x).shape == (n,)
    np.testing.assert_allclose(model.yaw(x), b[:, 6])
    np.testing.assert_allclose(model.center(x, L), b[:, :2])
    # the measurement of the initial state reproduces the box (velocity projected for CTRA/bicycle)
    np.testing.assert_allclose(model.h(x, L)[:, [0, 1, -1]], b[:, [0, 1, 6]])
    e = np.zeros((0, 7))
    x0, P0 = model.init_state(e, np.zeros((0, 2)))
    assert model.f(x0, 0.5, np.zeros(0)).shape == (0, S)
    assert model.Q(x0, 0.5, np.zeros(0)).shape == (0, S, S)


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_process_noise_symmetric_psd_and_zero_at_dt0(model):
    b, v = boxes(6)
    x, _ = model.init_state(b, v)
    x[:, 3] += 1.0  # non-zero second state component for the extended models
    Q = model.Q(x, np.linspace(0, 2, 6), b[:, 4])
    np.testing.assert_allclose(Q, Q.transpose(0, 2, 1), atol=1e-14)
    assert np.linalg.eigvalsh(Q).min() > -1e-12
    np.testing.assert_array_equal(Q[0], 0.0)
    assert np.all(np.diagonal(Q[1:], axis1=1, axis2=2).sum(axis=1) > 0)


@pytest.mark.parametrize("name", ["cv", "ca", "ctra", "bicycle"])
@pytest.mark.parametrize("heading", [0.0, np.pi / 6, 2.5, -2.0])
def test_velocity_is_vx_vy(name, heading):
    """A box heading ``heading`` at 5 m/s: velocity() is (vx, vy) and it moves along it."""
    model = make_model(name)
    speed = 5.0
    vel = speed * np.array([[np.cos(heading), np.sin(heading)]])
    box = np.array([[10.0, -3.0, 0.5, 1.8, 4.5, 1.6, heading]])
    x, _ = model.init_state(box, vel)
    np.testing.assert_allclose(model.velocity(x), vel, atol=1e-12)
    np.testing.assert_allclose(model.speed(x), [speed])
    x1 = model.f(x, 2.0, box[:, 4])
    np.testing.assert_allclose(model.center(x1, box[:, 4]), box[:, :2] + 2.0 * vel, atol=1e-9)
    np.testing.assert_allclose(model.velocity(x1), vel, atol=1e-9)
    np.testing.assert_allclose(model.h(x1, box[:, 4])[:, 2:4], vel, atol=1e-9)


def test_velocity_extended_with_slip_and_reverse():
    bike = Bicycle()
    x = np.array([[0, 0, 3.0, 0, 0.4, 0.2]])
    np.testing.assert_allclose(bike.velocity(x), 3.0 * np.array([[np.cos(0.6), np.sin(0.6)]]))
    ctra = CTRA()
    x = np.array([[0, 0, -2.0, 0, 0.4, 0.0]])  # reversing
    np.testing.assert_allclose(ctra.velocity(x), -2.0 * np.array([[np.cos(0.4), np.sin(0.4)]]))


def _ode_ctra(t, s):
    px, py, v, a, th, w = s
    return [v * np.cos(th), v * np.sin(th), a, 0.0, w, 0.0]


def _integrate(fun, x0, T):
    sol = solve_ivp(fun, (0, T), x0, rtol=1e-11, atol=1e-12)
    return sol.y[:, -1]


@pytest.mark.parametrize("w", [0.0, 1e-9, 1e-4, 0.3, 1.2, -2.5])
@pytest.mark.parametrize("T", [0.1, 0.5, 1.7])
def test_ctra_matches_ode(w, T):
    x0 = np.array([1.0, -2.0, 7.0, -1.5, 0.7, w])
    got = CTRA().f(x0[None], T)[0]
    want = _integrate(_ode_ctra, x0, T)
    want[4] = (want[4] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(got, want, atol=1e-8)


@pytest.mark.parametrize("ratios", [(0.6, 0.3), (0.8, 0.5)])
@pytest.mark.parametrize("beta", [0.0, 1e-10, 1e-3, 0.2, -0.45])
@pytest.mark.parametrize("T", [0.1, 0.5, 1.5])
def test_bicycle_matches_ode(ratios, beta, T):
    model = Bicycle(wheelbase_ratio=ratios[0], rear_ratio=ratios[1])
    length = 4.0
    L = ratios[0] * length
    lr = (1.0 - ratios[1]) * L

    def ode(t, s):
        px, py, v, a, th, b = s
        return [v * np.cos(th + b), v * np.sin(th + b), a, 0.0, v * np.sin(b) / lr, 0.0]

    x0 = np.array([3.0, 1.0, 6.0, 1.2, -0.4, beta])
    got = model.f(x0[None], T, np.array([length]))[0]
    want = _integrate(ode, x0, T)
    want[4] = (want[4] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(got, want, atol=1e-8)


def test_bicycle_rear_ratio_meaning():
    """Fast-Poly's geometry: CoG l_f = ratio L behind the front axle, l_r = (1 - ratio) L ahead
    of the rear one; tan(beta) = (l_r / L) tan(delta); the textbook yaw rate v cos(b) tan(d) / L."""
    model = Bicycle(wheelbase_ratio=0.6, rear_ratio=0.3)
    length, v, delta = 4.0, 5.0, 0.25
    L = 0.6 * length
    beta = np.arctan(0.7 * np.tan(delta))
    x = np.array([[0, 0, v, 0, 0.0, beta]])
    np.testing.assert_allclose(model.rear_distance(np.array([length])), [0.42 * length])
    np.testing.assert_allclose(model.steering_angle(x), [delta])
    dt = 1e-3
    yaw_rate = model.f(x, dt, np.array([length]))[0, 4] / dt
    np.testing.assert_allclose(yaw_rate, v * np.cos(beta) * np.tan(delta) / L, rtol=1e-9)
    with pytest.raises(ValueError, match="length"):
        model.f(x, 0.5)


@pytest.mark.parametrize(("ratios", "ahead"), [((0.6, 0.3), 0.12), ((0.8, 0.5), 0.0)])
def test_bicycle_state_is_the_centre_of_gravity(ratios, ahead):
    """The state holds the CoG, (0.5 - ratio) L ahead of the box centre (0.12 l for the paper's
    0.6 / 0.3, the centre for Fast-Poly's 0.8 / 0.5); boxes go in and out at their centre."""
    model = Bicycle(wheelbase_ratio=ratios[0], rear_ratio=ratios[1])
    box = np.array([[10.0, -3.0, 0.5, 1.8, 5.0, 1.6, np.pi / 3]])
    L = box[:, 4]
    x, _ = model.init_state(box, np.array([[1.0, 2.0]]))
    heading = np.array([np.cos(np.pi / 3), np.sin(np.pi / 3)])
    np.testing.assert_allclose(x[0, :2], box[0, :2] + ahead * 5.0 * heading, atol=1e-12)
    np.testing.assert_allclose(model.center(x, L), box[:, :2], atol=1e-12)
    np.testing.assert_allclose(model.h(x, L)[:, :2], box[:, :2], atol=1e-12)


def test_bicycle_slip_is_clipped():
    model = Bicycle(max_slip=0.4)
    x = np.array([[0, 0, 5.0, 0, 0.0, 0.9], [0, 0, 5.0, 0, 0.0, -3.0]])
    L = np.array([4.0, 4.0])
    xc = x.copy()
    xc[:, 5] = [0.4, -0.4]
    out, F = model.f_and_F(x, 0.5, L)
    np.testing.assert_allclose(out, model.f(xc, 0.5, L))
    np.testing.assert_array_equal(F[:, :, 5], 0.0)
    np.testing.assert_array_equal(out[:, 5], [0.4, -0.4])


def test_ca_exact_quadratic():
    x0 = np.array([[0.0, 1.0, 2.0, -1.0, 0.5, 0.25, 3.0]])
    T = 1.3
    got = CA().f(x0, T)[0]
    p = x0[0, :2] + x0[0, 2:4] * T + 0.5 * x0[0, 4:6] * T**2
    np.testing.assert_allclose(got[:2], p)
    np.testing.assert_allclose(got[2:4], x0[0, 2:4] + x0[0, 4:6] * T)
    np.testing.assert_allclose(got[6], 3.0)


def test_yaw_is_wrapped():
    x = np.array([[0, 0, 1.0, 0, 3.1, 1.0]])
    y = CTRA().f(x, 0.5)[0, 4]
    assert -np.pi <= y < np.pi
    np.testing.assert_allclose(y, 3.6 - 2 * np.pi)


def test_arc_integrals_against_quadrature_and_continuous():
    us = np.array([0.0, 1e-12, 1e-6, 0.1, 0.4999999, 0.5, 0.5000001, 1.0, 3.0, -7.0, 40.0])
    G = arc_integrals(us)
    for u, g in zip(us, G, strict=True):
        for n in range(3):
            re = quad(lambda t, u=u, n=n: t**n * np.cos(u * t), 0, 1, limit=200)[0]
            im = quad(lambda t, u=u, n=n: t**n * np.sin(u * t), 0, 1, limit=200)[0]
            assert abs(g[n] - (re + 1j * im)) < 1e-13, (u, n)
