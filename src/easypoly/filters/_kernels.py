"""Fused per-group predict and update kernels (numba), for the small batches of a tracker frame.

For N ~ 1-50 tracks the vectorised numpy path of :mod:`easypoly.filters.kalman` is dominated
by the overhead of its few dozen numpy calls; these kernels do the whole predict (adaptive Q,
f, F, Q, F P F^T + Q) or update (h, H, residual, flip, adaptive R, weighted Joseph update) of a
group in one call. They implement the same formulas as the numpy path (which stays the
reference; tests check the two agree) and run as plain Python when numba is absent (correct
but slow: :class:`~easypoly.filters.adaptive.TrackFilter` then uses numpy instead).

Model codes: 0 CV, 1 CA, 2 CTRA, 3 Bicycle. ``var`` (3,) holds the variances of the model's
noise inputs, zero-padded, and ``qdiag`` (S,) a fixed diagonal Q replacing them (empty: not
used; see :func:`kernel_spec`); ``adapt`` (7,) is ``[enabled, decrease, increase, low, high,
scale_min, scale_max]``.
"""

from __future__ import annotations

import math

import numpy as np

from easypoly._numba import njit
from easypoly.motion.linear import CA, CV
from easypoly.motion.nonlinear import CTRA, MIN_REAR_DISTANCE, Bicycle

__all__ = [
    "KERNEL_MODELS",
    "adapt_array",
    "has_kernel",
    "kernel_spec",
    "predict_kernel",
    "update_kernel",
]

#: Motion models (by name) that the kernels implement.
KERNEL_MODELS = ("cv", "ca", "ctra", "bicycle")
_KERNEL_TYPES = (CV, CA, CTRA, Bicycle)


def has_kernel(model) -> bool:
    """The kernels implement ``model``: one of the built-in classes itself, not a subclass
    (which may change the formulas but keep the name)."""
    return type(model) in _KERNEL_TYPES


_TWO_PI = 2.0 * math.pi


def kernel_spec(model) -> tuple[int, np.ndarray, np.ndarray, float, float, float]:
    """``(code, var (3,), qdiag (S,) or (0,), rear_distance_per_length, max_slip,
    cog_offset_per_length)`` of a motion model; ``var`` is its
    :meth:`~easypoly.motion.base.MotionModel.input_variances`, zero-padded; ``qdiag`` its fixed
    Q diagonal (empty when Q comes from the inputs); max_slip inf when unclipped."""
    name = model.name
    if name not in KERNEL_MODELS:
        raise ValueError(f"no kernel for motion model {name!r}")
    code = KERNEL_MODELS.index(name)
    inputs = model.input_variances()
    var = np.zeros(3)
    var[: inputs.size] = inputs
    qdiag = model.fixed_variances("q")
    qdiag = np.zeros(0) if qdiag is None else qdiag
    if name == "bicycle":
        max_slip = np.inf if model.max_slip is None else model.max_slip
        return code, var, qdiag, model.rear_per_length, max_slip, model.cog_per_length
    return code, var, qdiag, 0.0, 0.0, 0.0


def adapt_array(
    enabled: bool, decrease: float, increase: float, low: float, high: float, smin, smax
) -> np.ndarray:
    """The ``adapt`` parameter vector (None bounds become -inf / +inf)."""
    lo = -np.inf if smin is None else smin
    hi = np.inf if smax is None else smax
    return np.array([1.0 if enabled else 0.0, decrease, increase, low, high, lo, hi])


@njit
def _adapted(scale, metric, adapt):
    """``scale`` times the decrease / increase factor of ``adapt`` as ``metric`` is below / above
    its thresholds, clamped to the adapt bounds (``scale`` unchanged when adapting is off)."""
    if adapt[0] <= 0.0:
        return scale
    if metric < adapt[3]:
        scale = scale * adapt[1]
    elif metric > adapt[4]:
        scale = scale * adapt[2]
    return min(max(scale, adapt[5]), adapt[6])


@njit
def _wrap(angle):
    """``angle`` (rad) wrapped to [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi


@njit(boundscheck=False)
def predict_kernel(
    kind, var, qdiag, lr_per_length, max_slip, x, P, dt, q_scale, length, adapt, xo, Po, qo
):
    """Predict N tracks in place into ``xo`` (N, S), ``Po`` (N, S, S), ``qo`` (N,) q scales."""
    n, S = x.shape
    F = np.zeros((S, S))
    G = np.zeros((S, 3))
    FP = np.zeros((S, S))
    yaw = 6 if kind == 1 else 4
    fixed_q = qdiag.shape[0] > 0
    for i in range(n):
        T = dt[i]
        # adaptive process noise from the speed of the state before prediction
        if kind <= 1:
            sp = math.sqrt(x[i, 2] * x[i, 2] + x[i, 3] * x[i, 3])
        else:
            sp = abs(x[i, 2])
        qs = _adapted(q_scale[i], sp, adapt)
        qo[i] = qs
        for r in range(S):
            xo[i, r] = x[i, r]
            for c in range(S):
                F[r, c] = 1.0 if r == c else 0.0
            for c in range(3):
                G[r, c] = 0.0
        T2 = 0.5 * T * T
        T3 = T * T * T / 6.0
        if kind == 0:
            xo[i, 0] = x[i, 0] + x[i, 2] * T
            xo[i, 1] = x[i, 1] + x[i, 3] * T
            F[0, 2] = T
            F[1, 3] = T
            G[0, 0] = T2
            G[2, 0] = T
            G[1, 1] = T2
            G[3, 1] = T
            G[4, 2] = T
        elif kind == 1:
            xo[i, 0] = x[i, 0] + x[i, 2] * T + x[i, 4] * T2
            xo[i, 1] = x[i, 1] + x[i, 3] * T + x[i, 5] * T2
            xo[i, 2] = x[i, 2] + x[i, 4] * T
            xo[i, 3] = x[i, 3] + x[i, 5] * T
            F[0, 2] = T
            F[1, 3] = T
            F[2, 4] = T
            F[3, 5] = T
            F[0, 4] = T2
            F[1, 5] = T2
            G[0, 0] = T3
            G[2, 0] = T2
            G[4, 0] = T
            G[1, 1] = T3
            G[3, 1] = T2
            G[5, 1] = T
            G[6, 2] = T
        else:
            v = x[i, 2]
            a = x[i, 3]
            th = x[i, 4]
            b = x[i, 5]
            inside = 1.0
            s = 0.0
            k = 0.0
            dk = 0.0
            if kind == 2:
                u = b * T
            else:
                lr = max(lr_per_length * length[i], MIN_REAR_DISTANCE)
                if abs(b) >= max_slip:
                    inside = 0.0
                    b = min(max(b, -max_slip), max_slip)
                    xo[i, 5] = b
                s = v * T + a * T2
                k = math.sin(b) / lr
                dk = math.cos(b) / lr
                u = k * s
            # arc integrals G_n(u) = int_0^1 t^n e^{iut} dt, n = 0, 1, 2
            if abs(u) < 0.5:
                g0 = 0j
                g1 = 0j
                g2 = 0j
                term = 1.0 + 0j
                for m in range(14):
                    g0 += term / (m + 1)
                    g1 += term / (m + 2)
                    g2 += term / (m + 3)
                    term = term * (1j * u) / (m + 1)
            else:
                iu = 1j * u
                eu = complex(math.cos(u), math.sin(u))
                g0 = (eu - 1.0) / iu
                g1 = (eu - g0) / iu
                g2 = (eu - 2.0 * g1) / iu
            if kind == 2:
                e = complex(math.cos(th), math.sin(th))
                D = e * (v * T * g0 + a * T * T * g1)
                d0 = e * T * g0
                d1 = e * T * T * g1
                d3 = 1j * e * T * T * (v * g1 + a * T * g2)
                F[4, 5] = T
                G[0, 1] = -e.imag * v * T3
                G[1, 1] = e.real * v * T3
                G[4, 1] = T2
            else:
                e = complex(math.cos(th + b), math.sin(th + b))
                D = e * s * g0
                end = e * complex(math.cos(u), math.sin(u))
                d0 = end * T
                d1 = end * T2
                d3 = 1j * D + 1j * e * s * s * g1 * dk
                F[4, 2] = k * T
                F[4, 3] = k * T2
                F[4, 5] = s * dk
                G[0, 1] = -e.imag * v * T2
                G[1, 1] = e.real * v * T2
                G[4, 1] = s * dk * (0.5 * T)
                G[4, 2] = T
            # shared by CTRA and Bicycle: heading, jerk column of G (position, speed, acceleration)
            d2 = 1j * D
            xo[i, 4] = th + u
            G[0, 0] = e.real * T3
            G[1, 0] = e.imag * T3
            G[2, 0] = T2
            G[3, 0] = T
            G[5, 1] = T
            xo[i, 0] = x[i, 0] + D.real
            xo[i, 1] = x[i, 1] + D.imag
            xo[i, 2] = v + a * T
            F[0, 2] = d0.real
            F[1, 2] = d0.imag
            F[0, 3] = d1.real
            F[1, 3] = d1.imag
            F[0, 4] = d2.real
            F[1, 4] = d2.imag
            F[0, 5] = d3.real
            F[1, 5] = d3.imag
            F[2, 3] = T
            if inside == 0.0:
                for r in range(S):
                    F[r, 5] = 0.0
        xo[i, yaw] = _wrap(xo[i, yaw])
        # P' = F P F^T + qs Q, Q = G diag(var) G^T or diag(qdiag); symmetrised
        for r in range(S):
            for c in range(S):
                acc = 0.0
                for m in range(S):
                    acc += F[r, m] * P[i, m, c]
                FP[r, c] = acc
        for r in range(S):
            for c in range(r, S):
                acc = 0.0
                for m in range(S):
                    acc += FP[r, m] * F[c, m]
                q = 0.0
                if fixed_q:
                    if r == c:
                        q = qdiag[r]
                else:
                    for m in range(3):
                        q += G[r, m] * var[m] * G[c, m]
                Po[i, r, c] = acc + qs * q
        for r in range(S):
            for c in range(r):
                Po[i, r, c] = Po[i, c, r]


@njit(boundscheck=False)
def update_kernel(
    kind, meas_vel, cog, x, P, z, R, weight, r_scale, flip, adapt, length, xo, Po, ro, rso
):
    """Update N tracks into ``xo``, ``Po``, residuals ``ro`` (N, M) and r scales ``rso`` (N,).

    ``R`` is (1, M, M) (shared) or (N, M, M); ``weight`` (N,) detection confidences; ``cog``
    the Bicycle's CoG offset per metre of ``length`` (N,) (0: the state is the box centre).
    """
    n, S = x.shape
    M = z.shape[1]
    H = np.zeros((M, S))
    hx = np.zeros(M)
    PHt = np.zeros((S, M))
    Sm = np.zeros((M, M))
    Lc = np.zeros((M, M))
    K = np.zeros((S, M))
    Y = np.zeros((M, S))
    A = np.zeros((S, S))
    AP = np.zeros((S, S))
    KR = np.zeros((S, M))
    Re = np.zeros((M, M))
    yaw = 6 if kind == 1 else 4
    for i in range(n):
        for r in range(M):
            for c in range(S):
                H[r, c] = 0.0
        # h(x) and H
        H[0, 0] = 1.0
        H[1, 1] = 1.0
        hx[0] = x[i, 0]
        hx[1] = x[i, 1]
        H[M - 1, yaw] = 1.0
        hx[M - 1] = x[i, yaw]
        if meas_vel:
            if kind <= 1:
                H[2, 2] = 1.0
                H[3, 3] = 1.0
                hx[2] = x[i, 2]
                hx[3] = x[i, 3]
            else:
                course = x[i, 4] + (x[i, 5] if kind == 3 else 0.0)
                cc = math.cos(course)
                sc = math.sin(course)
                v = x[i, 2]
                hx[2] = v * cc
                hx[3] = v * sc
                H[2, 2] = cc
                H[3, 2] = sc
                H[2, 4] = -v * sc
                H[3, 4] = v * cc
                if kind == 3:
                    H[2, 5] = -v * sc
                    H[3, 5] = v * cc
        if cog != 0.0:  # the box centre lies cog * length behind the CoG
            d = cog * length[i]
            cy = math.cos(x[i, 4])
            sy = math.sin(x[i, 4])
            hx[0] -= d * cy
            hx[1] -= d * sy
            H[0, 4] = d * sy
            H[1, 4] = -d * cy
        # residual, heading wrapped (and flip-corrected)
        for r in range(M):
            ro[i, r] = z[i, r] - hx[r]
        ry = _wrap(ro[i, M - 1])
        if flip and abs(ry) > 0.5 * math.pi:
            ry = ry - math.copysign(math.pi, ry)
        ro[i, M - 1] = ry
        # adaptive measurement noise from the residual norm
        nrm = 0.0
        for r in range(M):
            nrm += ro[i, r] * ro[i, r]
        rs = _adapted(r_scale[i], math.sqrt(nrm), adapt)
        rso[i] = rs
        ri = i if R.shape[0] > 1 else 0
        for r in range(M):
            for c in range(M):
                Re[r, c] = R[ri, r, c] * rs
        # S = H P H^T + R
        for r in range(S):
            for c in range(M):
                acc = 0.0
                for m in range(S):
                    acc += P[i, r, m] * H[c, m]
                PHt[r, c] = acc
        for r in range(M):
            for c in range(M):
                acc = 0.0
                for m in range(S):
                    acc += H[r, m] * PHt[m, c]
                Sm[r, c] = acc + Re[r, c]
        # Cholesky S = L L^T, then K^T = S^-1 (P H^T)^T by two triangular solves
        for r in range(M):
            for c in range(r + 1):
                acc = Sm[r, c]
                for m in range(c):
                    acc -= Lc[r, m] * Lc[c, m]
                if r == c:
                    Lc[r, r] = math.sqrt(acc)
                else:
                    Lc[r, c] = acc / Lc[c, c]
        for col in range(S):
            for r in range(M):
                acc = PHt[col, r]
                for m in range(r):
                    acc -= Lc[r, m] * Y[m, col]
                Y[r, col] = acc / Lc[r, r]
            for r in range(M - 1, -1, -1):
                acc = Y[r, col]
                for m in range(r + 1, M):
                    acc -= Lc[m, r] * K[col, m]
                K[col, r] = acc / Lc[r, r]
        w = weight[i]
        for r in range(S):
            acc = 0.0
            for c in range(M):
                K[r, c] *= w
                acc += K[r, c] * ro[i, c]
            xo[i, r] = x[i, r] + acc
        xo[i, yaw] = _wrap(xo[i, yaw])
        # Joseph form: (I - wKH) P (I - wKH)^T + (wK) R (wK)^T
        for r in range(S):
            for c in range(S):
                acc = 1.0 if r == c else 0.0
                for m in range(M):
                    acc -= K[r, m] * H[m, c]
                A[r, c] = acc
        for r in range(S):
            for c in range(S):
                acc = 0.0
                for m in range(S):
                    acc += A[r, m] * P[i, m, c]
                AP[r, c] = acc
            for c in range(M):
                acc = 0.0
                for m in range(M):
                    acc += K[r, m] * Re[m, c]
                KR[r, c] = acc
        for r in range(S):
            for c in range(r, S):
                acc = 0.0
                for m in range(S):
                    acc += AP[r, m] * A[c, m]
                for m in range(M):
                    acc += KR[r, m] * K[c, m]
                Po[i, r, c] = acc
        for r in range(S):
            for c in range(r):
                Po[i, r, c] = Po[i, c, r]
