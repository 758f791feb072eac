"""The fused predict/update kernels agree with the vectorised numpy reference path."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.filters import AdaptiveNoise, TrackFilter
from easypoly.motion import CA, CTRA, CV, Bicycle

MODELS = {
    "cv": CV(),
    "ca": CA(),
    "ctra": CTRA(),
    "bicycle": Bicycle(),
    "bicycle-fastpoly": Bicycle(wheelbase_ratio=0.8, rear_ratio=0.5),
    "cv-novel": CV(measure_velocity=False),
    "ctra-novel": CTRA(measure_velocity=False),
    "bicycle-novel": Bicycle(measure_velocity=False),
    # Fast-Poly's noise form: fixed diagonal Q per step, R and new-track P
    "ctra-fixed": CTRA(
        q_fixed={"pos": 1, "vel": 1, "acc": 1, "yaw": 1, "turn": 1},
        r_fixed={"pos": 1, "vel": 1, "yaw": 1},
        p0_fixed={"pos": 4, "vel": 1000, "acc": 4, "yaw": 1, "turn": 0.1},
    ),
    "bicycle-fixed": Bicycle(
        max_slip=None,
        q_fixed={"pos": 0.8, "vel": 1.6, "acc": 0.8, "yaw": 0.4, "turn": 0.2},
        r_fixed={"pos": 1, "vel": 2, "yaw": 0.5},
    ),
    "cv-fixed": CV(
        q_fixed={"pos": 0.04, "vel": 0.08, "yaw": 0.02},
        r_fixed={"pos": 1e-3, "vel": 2e-3, "yaw": 5e-4},
    ),
}


def _start(model, n, rng):
    b = np.zeros((n, 7))
    b[:, :2] = rng.normal(scale=20, size=(n, 2))
    b[:, 3:6] = rng.uniform(0.5, 6, size=(n, 3))
    b[:, 6] = rng.uniform(-np.pi, np.pi, size=n)
    v = rng.normal(scale=6, size=(n, 2))
    return b, v


def _pair(model, **kw):
    return TrackFilter(model, use_numba=True, **kw), TrackFilter(model, use_numba=False, **kw)


def _close(a, b):
    for u, w in zip(a, b, strict=True):
        np.testing.assert_allclose(u, w, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", list(MODELS))
@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"adaptive": None, "confidence_weighting": False, "flip_heading": False},
        {"adaptive": AdaptiveNoise(scale_min=None, scale_max=None, r_low=3.0)},
        {"adaptive": AdaptiveNoise(r_low=3.0, q_low=4.0, accumulate=False)},
        {"weight_floor": 0.4},
    ],
)
def test_kernel_matches_numpy(name, kw):
    model = MODELS[name]
    rng = np.random.default_rng(len(name))
    n = 7
    fk, fn = _pair(model, **kw)
    b, v = _start(model, n, rng)
    L = b[:, 4]
    xk, Pk, qk, rk = fk.init(b, v)
    xn, Pn, qn, rn = xk.copy(), Pk.copy(), qk.copy(), rk.copy()
    for step in range(8):
        dt = rng.uniform(0.0, 1.5, size=n) if step % 2 else 0.5
        xk, Pk, qk = fk.predict(xk, Pk, dt, qk, L)
        xn, Pn, qn = fn.predict(xn, Pn, dt, qn, L)
        _close((xk, Pk, qk), (xn, Pn, qn))
        z = model.h(xn, L) + rng.normal(scale=rng.uniform(0.05, 4.0), size=(n, model.meas_dim))
        z[: n // 2, -1] += np.pi  # some flipped headings
        score = rng.uniform(0.0, 1.0, size=n)
        R = None if step % 3 else model.R * rng.uniform(0.2, 5.0, size=(n, 1, 1))
        (xk, Pk, resk), rk = fk.update(xk, Pk, z, score, rk, R, L)
        (xn, Pn, resn), rn = fn.update(xn, Pn, z, score, rn, R, L)
        _close((xk, Pk, resk, rk), (xn, Pn, resn, rn))
        np.testing.assert_array_equal(Pk, Pk.transpose(0, 2, 1))


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(["ctra", "bicycle"]),
    st.integers(0, 2**31 - 1),
    st.sampled_from([0.0, 1e-12, -1e-7, 0.3, -1.1]),
    st.floats(0.01, 2.0),
)
def test_kernel_matches_numpy_at_the_limits(name, seed, rate, dt):
    """Yaw rate / slip near 0 and around the series/closed-form seam."""
    model = MODELS[name]
    rng = np.random.default_rng(seed)
    fk, fn = _pair(model)
    b, v = _start(model, 3, rng)
    x, P, q, r = fk.init(b, v)
    x[:, 5] = rate + np.array([0.0, 0.5 / dt, -0.5 / dt]) * (name == "ctra")
    x[:, 3] = rng.normal(size=3)
    _close(fk.predict(x, P, dt, q, b[:, 4]), fn.predict(x, P, dt, q, b[:, 4]))


def test_kernel_empty_and_errors():
    for model in MODELS.values():
        fk = TrackFilter(model, use_numba=True)
        x, P, q, r = fk.init(np.zeros((0, 7)), np.zeros((0, 2)))
        x2, P2, q2 = fk.predict(x, P, 0.5, q, np.zeros(0))
        z = np.zeros((0, model.meas_dim))
        (x3, P3, res), r2 = fk.update(x2, P2, z, np.zeros(0), r, length=np.zeros(0))
        assert x3.shape == (0, model.state_dim) and res.shape == (0, model.meas_dim)
    fk = TrackFilter(Bicycle(), use_numba=True)
    x, P, q, r = fk.init(np.ones((1, 7)), np.ones((1, 2)))
    with pytest.raises(ValueError, match="length"):
        fk.predict(x, P, 0.5, q)
    with pytest.raises(ValueError, match="length"):
        fk.update(x, P, fk.model.h(x, np.ones(1)), np.ones(1), r)


def test_kernel_refuses_wrong_shapes():
    model = CTRA()
    fk = TrackFilter(model, use_numba=True)
    x, P, q, r = fk.init(np.ones((3, 7)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="P has shape"):
        fk.predict(x, P[:2], 0.5, q)
    with pytest.raises(ValueError, match="q_scale"):
        fk.predict(x, P, 0.5, q[:1])
    with pytest.raises(ValueError, match="expected a scalar"):
        fk.predict(x, P, np.ones(2), q)
    z = model.h(x)
    with pytest.raises(ValueError, match="z has shape"):
        fk.update(x, P, z[:, :3], np.ones(3), r)
    with pytest.raises(ValueError, match="score"):
        fk.update(x, P, z, np.ones(2), r)
    with pytest.raises(ValueError, match="R has shape"):
        fk.update(x, P, z, np.ones(3), r, R=np.eye(3))


def test_warm_up_runs():
    from easypoly.filters import warm_up

    warm_up()


def test_model_without_kernel_uses_numpy():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class SlowCV(CV):
        name = "slow-cv"

    tf = TrackFilter(SlowCV())
    x, P, q, r = tf.init(np.ones((2, 7)), np.ones((2, 2)))
    got = tf.predict(x, P, 0.5, q)
    want = TrackFilter(CV(), use_numba=False).predict(x, P, 0.5, q)
    _close(got, want)
    with pytest.raises(ValueError, match="no numba kernel"):
        TrackFilter(SlowCV(), use_numba=True)


def test_degenerate_bicycle_length_stays_finite():
    fk, fn = _pair(Bicycle())
    x, P, q, r = fk.init(np.ones((2, 7)), np.ones((2, 2)))
    x[:, 5] = 0.2
    L = np.array([0.0, 1e-9])
    got, want = fk.predict(x, P, 0.5, q, L), fn.predict(x, P, 0.5, q, L)
    assert all(np.all(np.isfinite(a)) for a in got)
    _close(got, want)
