"""Analytic Jacobians F and H against central finite differences (Hypothesis), including the
yaw rate -> 0 (CTRA) and slip angle -> 0 (Bicycle) limits and the series/closed-form seam."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from easypoly.boxes import wrap_angle
from easypoly.motion import CA, CTRA, CV, Bicycle

STEP = 1e-6


def fd_jacobian(fun, x, yaw_out):
    """Central differences of fun: (S,) -> (K,), yaw output components compared wrapped."""
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = STEP
        d = fun(x + e) - fun(x - e)
        if yaw_out is not None:
            d[yaw_out] = wrap_angle(d[yaw_out])
        cols.append(d / (2 * STEP))
    return np.stack(cols, axis=-1)


finite = dict(allow_nan=False, allow_infinity=False)
# rates at and near the limits, near the series/closed-form seam (|u| = 0.5), and ordinary
rates = st.one_of(
    st.sampled_from([0.0, 1e-12, -1e-9, 1e-6, -1e-4]),
    st.floats(-2.0, 2.0, **finite),
)
dts = st.one_of(st.sampled_from([0.5, 0.1, 1e-3]), st.floats(0.01, 2.0, **finite))


def state6(draw_rate):
    return st.tuples(
        st.floats(-50, 50, **finite),
        st.floats(-50, 50, **finite),
        st.floats(-20, 20, **finite),
        st.floats(-4, 4, **finite),
        st.floats(-3.1, 3.1, **finite),
        draw_rate,
    ).map(np.array)


def check(model, x, dt, length):
    L = None if length is None else np.array([length])
    F = model.F(x[None], dt, L)[0]
    want = fd_jacobian(lambda s: model.f(s[None], dt, L)[0], x, model.yaw_index)
    np.testing.assert_allclose(F, want, rtol=1e-5, atol=1e-5)
    H = np.broadcast_to(model.H(x[None], L), (1, model.meas_dim, model.state_dim))[0]
    want_h = fd_jacobian(lambda s: model.h(s[None], L)[0], x, model.yaw_meas_index)
    np.testing.assert_allclose(H, want_h, rtol=1e-6, atol=1e-6)


@settings(max_examples=150, deadline=None)
@given(state6(rates), dts)
def test_ctra_jacobians(x, dt):
    check(CTRA(), x, dt, None)
    check(CTRA(measure_velocity=False), x, dt, None)


@settings(max_examples=150, deadline=None)
@given(
    state6(
        st.one_of(
            st.sampled_from([0.0, 1e-12, -1e-9, 1e-6]),
            # beyond max_slip (0.5) the map is clipped; skip the kink itself
            st.floats(-1.2, 1.2, **finite).filter(lambda b: abs(abs(b) - 0.5) > 1e-4),
        )
    ),
    dts,
    st.floats(0.5, 12.0, **finite),
    st.sampled_from([(0.6, 0.3), (0.8, 0.5), (1.0, 0.0)]),
)
def test_bicycle_jacobians(x, dt, length, ratios):
    check(Bicycle(wheelbase_ratio=ratios[0], rear_ratio=ratios[1]), x, dt, length)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-20, 20, **finite), min_size=7, max_size=7).map(np.array), dts)
def test_linear_jacobians(v, dt):
    check(CV(), v[:5], dt, None)
    check(CV(measure_velocity=False), v[:5], dt, None)
    check(CA(), v, dt, None)


def test_jacobian_continuous_across_the_limit():
    """F at yaw rate / slip exactly 0 equals the limit of F at tiny non-zero values."""
    x = np.array([[1.0, 2.0, 8.0, 1.0, 0.3, 0.0]])
    for model, L in [(CTRA(), None), (Bicycle(), np.array([4.0]))]:
        F0 = model.F(x, 0.5, L)
        for eps in [1e-12, 1e-8, -1e-8]:
            xe = x.copy()
            xe[0, 5] = eps
            np.testing.assert_allclose(model.F(xe, 0.5, L), F0, atol=1e-6)
            np.testing.assert_allclose(model.f(xe, 0.5, L), model.f(x, 0.5, L), atol=1e-6)
        assert np.all(np.isfinite(F0))
