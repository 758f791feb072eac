"""Generic per-group predict and update kernels (numba), for the small batches of a tracker frame.

For N ~ 1-50 tracks the vectorised numpy path of :mod:`easypoly.filters.kalman` is dominated
by the overhead of its few dozen numpy calls; these kernels do the whole predict (adaptive Q,
f, F, Q, F P F^T + Q) or update (h, H, residual, flip, adaptive R, weighted Joseph update) of a
group in one call. The physics is the motion model's: its scalar kernels
(:class:`easypoly.motion.base.Kernels`: speed, transition, measurement, one track per call)
are bound into one specialised copy of each generic kernel per model class
(:func:`specialised`), compiled and cached by numba like any ``njit`` kernel. They implement
the same formulas as the numpy path (which stays the reference; tests check the two agree)
and run as plain Python when numba is absent (correct but slow:
:class:`~easypoly.filters.adaptive.TrackFilter` then uses numpy instead).

``var`` (I,) holds the variances of the model's noise inputs and ``qdiag`` (S,) a fixed
diagonal Q replacing them (empty: not used); ``params`` (P,) the model's
:meth:`~easypoly.motion.base.MotionModel.kernel_params`; ``length`` (N,) box lengths (m), or
empty when the model does not read them; ``adapt`` (8,) is ``[enabled, decrease, increase,
low, high, scale_min, scale_max, accumulate]``.
"""

from __future__ import annotations

import functools
import hashlib
import math
import types

import numpy as np

from easypoly._numba import njit

__all__ = ["adapt_array", "has_kernel", "specialised"]


def has_kernel(model) -> bool:
    """``model``'s class itself sets scalar kernels (a subclass of a model with kernels may
    change the formulas and keeps the numpy path until it sets its own)."""
    return type(model).__dict__.get("kernels") is not None


@functools.cache
def specialised(cls: type, inputs: int) -> tuple:
    """``(predict, update)``: :func:`predict_kernel` and :func:`update_kernel` bound to the
    scalar kernels of the motion model class ``cls``, its number of state components and its
    number of noise inputs (compile-time constants: the matrix loops unroll), built once per
    class.

    Each copy is an ``njit`` kernel named after the class, a digest of the scalar kernels'
    code and the two sizes, so numba caches one entry per model and a changed model kernel
    (even one defined in another file, which numba's cache check does not read) compiles
    afresh."""
    k = cls.__dict__["kernels"]
    states = len(cls.state_names)
    tag = f"{cls.__name__}_{_digest(k)}_{states}"
    return (
        _bind(
            predict_kernel,
            f"{tag}_{inputs}",
            _speed=k.speed,
            _transition=k.transition,
            _STATES=states,
            _INPUTS=inputs,
        ),
        _bind(update_kernel, tag, _measurement=k.measurement, _STATES=states),
    )


def _bind(func, tag: str, **kernels):
    """``func`` with the module globals ``kernels`` replaced, as an ``njit`` kernel named
    ``{func}_{tag}`` (a copy with its own globals, not a closure: numba caches it by name)."""
    env = dict(func.__globals__, **kernels)
    copy = types.FunctionType(func.__code__, env, func.__name__, func.__defaults__)
    copy.__qualname__ = f"{func.__qualname__}_{tag}"
    copy.__module__ = func.__module__
    copy.__doc__ = func.__doc__
    return njit(boundscheck=False)(copy)


def _digest(funcs) -> str:
    """12 hex digits over the code of ``funcs`` and of what they read from their module
    globals (numbers, arrays, and the functions they call, recursively): everything numba
    compiles into a caller."""
    h = hashlib.sha256()
    todo, seen = list(funcs), set()
    while todo:
        func = todo.pop()
        func = getattr(func, "py_func", func)  # an easypoly or numba njit kernel
        if id(func) in seen:
            continue
        seen.add(id(func))
        code = func.__code__
        h.update(_code_bytes(code))
        for name in code.co_names:
            value = func.__globals__.get(name)
            if isinstance(value, (bool, int, float, complex, str, tuple)):
                h.update(f"{name}={value!r}".encode())
            elif isinstance(value, np.ndarray):
                h.update(name.encode() + value.tobytes())
            elif hasattr(getattr(value, "py_func", value), "__code__"):
                todo.append(value)
    return h.hexdigest()[:12]


def _code_bytes(code: types.CodeType) -> bytes:
    """The bytecode, names and constants (nested code included) of ``code``."""
    consts = [
        _code_bytes(c) if isinstance(c, types.CodeType) else repr(c).encode()
        for c in code.co_consts
    ]
    return b"|".join([code.co_code, repr(code.co_names).encode(), *consts])


def _unbound(*args):
    raise TypeError("a generic kernel runs only bound to a model's kernels (specialised)")


# the model's scalar kernels, state size and number of noise inputs, bound per model by
# ``specialised``
_speed = _transition = _measurement = _unbound
_STATES = _INPUTS = 0
_TWO_PI = 2.0 * math.pi


def adapt_array(
    enabled: bool,
    decrease: float,
    increase: float,
    low: float,
    high: float,
    smin,
    smax,
    accumulate: bool = True,
) -> np.ndarray:
    """The ``adapt`` parameter vector (None bounds become -inf / +inf)."""
    lo = -np.inf if smin is None else smin
    hi = np.inf if smax is None else smax
    on = 1.0 if enabled else 0.0
    return np.array([on, decrease, increase, low, high, lo, hi, 1.0 if accumulate else 0.0])


@njit
def _adapted(scale, metric, adapt):
    """``scale`` (1 when the factors do not accumulate) times the decrease / increase factor of
    ``adapt`` as ``metric`` is below / above its thresholds, clamped to the adapt bounds
    (``scale`` unchanged when adapting is off)."""
    if adapt[0] <= 0.0:
        return scale
    if adapt[7] <= 0.0:
        scale = 1.0
    if metric < adapt[3]:
        scale = scale * adapt[1]
    elif metric > adapt[4]:
        scale = scale * adapt[2]
    return min(max(scale, adapt[5]), adapt[6])


@njit
def _wrap(angle):
    """``angle`` (rad) wrapped to [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi


def predict_kernel(x, P, dt, q_scale, length, params, var, qdiag, yaw, adapt, xo, Po, qo):
    """Predict N tracks into ``xo`` (N, S), ``Po`` (N, S, S), ``qo`` (N,) q scales; ``yaw``
    the heading's state index. Runs bound to a model (:func:`specialised`)."""
    n = x.shape[0]
    S = _STATES  # = x.shape[1] (the caller checks)
    F = np.zeros((S, S))
    G = np.zeros((S, _INPUTS))
    FP = np.zeros((S, S))
    fixed_q = qdiag.shape[0] > 0
    for i in range(n):
        # adaptive process noise from the speed of the state before prediction
        qs = _adapted(q_scale[i], _speed(x, i), adapt)
        qo[i] = qs
        for r in range(S):
            xo[i, r] = x[i, r]
            for c in range(S):
                F[r, c] = 1.0 if r == c else 0.0
            for c in range(_INPUTS):
                G[r, c] = 0.0
        L = length[i] if length.shape[0] > 0 else math.nan
        _transition(x, i, dt[i], L, params, xo, F, G)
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
                    for m in range(_INPUTS):
                        q += G[r, m] * var[m] * G[c, m]
                Po[i, r, c] = acc + qs * q
        for r in range(S):
            for c in range(r):
                Po[i, r, c] = Po[i, c, r]


def update_kernel(
    x, P, z, R, weight, r_scale, length, params, yaw, yaw_meas, flip, adapt, xo, Po, ro, rso
):
    """Update N tracks into ``xo``, ``Po``, residuals ``ro`` (N, M) and r scales ``rso`` (N,).

    ``R`` is (1, M, M) (shared) or (N, M, M); ``weight`` (N,) detection confidences; ``yaw``,
    ``yaw_meas`` the heading's index in the state and in the measurement; ``flip``: correct
    measured headings off by more than pi/2. Runs bound to a model (:func:`specialised`).
    """
    n = x.shape[0]
    S = _STATES  # = x.shape[1] (the caller checks)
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
    for i in range(n):
        for r in range(M):
            for c in range(S):
                H[r, c] = 0.0
        _measurement(x, i, length[i] if length.shape[0] > 0 else math.nan, params, hx, H)
        # residual, heading wrapped (and flip-corrected)
        for r in range(M):
            ro[i, r] = z[i, r] - hx[r]
        ry = _wrap(ro[i, yaw_meas])
        if flip and abs(ry) > 0.5 * math.pi:
            ry = ry - math.copysign(math.pi, ry)
        ro[i, yaw_meas] = ry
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
