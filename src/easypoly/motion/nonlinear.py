"""Extended (non-linear) motion models: their shared code and CTRA (the Bicycle: ``bicycle``).

CTRA and the Bicycle integrate their motion exactly over dt with the arc integrals of
:func:`easypoly.motion.base.arc_integrals`, so there is no division by the turn rate
(CTRA) or by the slip angle (Bicycle) and the straight-line limit is smooth. Positions are
handled as complex numbers ``x + i y`` internally. Both also carry the scalar kernels of the
filters' numba path (:class:`~.base.Kernels`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from easypoly._numba import njit
from easypoly.boxes import wrap_angle
from easypoly.motion.base import (
    Kernels,
    MotionModel,
    arc_integrals,
    as_dt,
    scalar_arc_integrals,
    white_input_noise,
)

__all__ = ["CTRA", "MIN_REAR_DISTANCE"]

#: Floor (m) of the Bicycle's rear-axle-to-CoG distance.
MIN_REAR_DISTANCE = 1e-3


def _step(x: np.ndarray, T: np.ndarray, D: np.ndarray, dD: np.ndarray, yaw: np.ndarray):
    """Shared part of a CTRA / Bicycle step of ``T`` (N,) seconds: the states moved by the
    complex displacement ``D`` (N,), speed ``v + a T`` and heading ``yaw`` (wrapped), and the
    Jacobian with the position rows ``dD`` (N, 4) = dD / d(v, a, yaw, state 5) and dv'/da = T
    (the caller fills the heading rows)."""
    out = x.copy()
    out[:, 0] += D.real
    out[:, 1] += D.imag
    out[:, 2] += x[:, 3] * T
    out[:, 4] = wrap_angle(yaw)
    F = np.broadcast_to(np.eye(6), (x.shape[0], 6, 6)).copy()
    F[:, 0, 2:] = dD.real
    F[:, 1, 2:] = dD.imag
    F[:, 2, 3] = T
    return out, F


def _jerk_gain(e: np.ndarray, T: np.ndarray, inputs: int) -> np.ndarray:
    """(N, 6, inputs) noise gain whose column 0 is white jerk along the unit complex direction
    ``e`` (N,) over ``T`` (N,) s, through position, speed and acceleration; the caller fills
    the other columns."""
    G = np.zeros((T.shape[0], 6, inputs))
    pj = e * (T**3 / 6.0)
    G[:, 0, 0], G[:, 1, 0], G[:, 2, 0], G[:, 3, 0] = pj.real, pj.imag, T * T / 2.0, T
    return G


@njit(inline="always")
def _heading_speed(x, i):
    """Ground speed (m/s) of track ``i`` of states (N, S) with the signed speed at 2."""
    return abs(x[i, 2])


@njit(inline="always")
def _turn_step(x, i, T, u, D, d0, d1, d3, e, xo, F, G):
    """Shared end of a CTRA / Bicycle kernel step of ``T`` s (as :func:`_step` and
    :func:`_jerk_gain`): the position moved by the complex ``D``, the speed by ``a T``, the
    heading turned by ``u``; F's position rows from dD / d(v, a, state 5) = ``d0, d1, d3``
    (dD / dyaw = i D); G's jerk column along the unit complex ``e`` and input 1 on state 5."""
    T2 = 0.5 * T * T
    T3 = T * T * T / 6.0
    d2 = 1j * D
    xo[i, 4] = x[i, 4] + u
    G[0, 0] = e.real * T3
    G[1, 0] = e.imag * T3
    G[2, 0] = T2
    G[3, 0] = T
    G[5, 1] = T
    xo[i, 0] = x[i, 0] + D.real
    xo[i, 1] = x[i, 1] + D.imag
    xo[i, 2] = x[i, 2] + x[i, 3] * T
    F[0, 2] = d0.real
    F[1, 2] = d0.imag
    F[0, 3] = d1.real
    F[1, 3] = d1.imag
    F[0, 4] = d2.real
    F[1, 4] = d2.imag
    F[0, 5] = d3.real
    F[1, 5] = d3.imag
    F[2, 3] = T


@njit(inline="always")
def _ctra_transition(x, i, T, length, params, xo, F, G):
    """CTRA's step of ``T`` s (see :class:`~.base.Kernels`)."""
    T2 = 0.5 * T * T
    T3 = T * T * T / 6.0
    v = x[i, 2]
    a = x[i, 3]
    th = x[i, 4]
    u = x[i, 5] * T
    g0, g1, g2 = scalar_arc_integrals(u)
    e = complex(math.cos(th), math.sin(th))
    D = e * (v * T * g0 + a * T * T * g1)
    d3 = 1j * e * T * T * (v * g1 + a * T * g2)
    F[4, 5] = T
    G[0, 1] = -e.imag * v * T3
    G[1, 1] = e.real * v * T3
    G[4, 1] = T2
    _turn_step(x, i, T, u, D, e * T * g0, e * T * T * g1, d3, e, xo, F, G)


@njit(inline="always")
def _course_measurement(x, i, course, hx, H):
    """``h(x)``, ``H`` of a state ``[x, y, v, a, yaw, *]`` whose velocity points along
    ``course`` (rad), as :meth:`_ExtendedModel.h_and_H` without the slip column."""
    M = hx.shape[0]
    H[0, 0] = 1.0
    H[1, 1] = 1.0
    hx[0] = x[i, 0]
    hx[1] = x[i, 1]
    H[M - 1, 4] = 1.0
    hx[M - 1] = x[i, 4]
    if M == 5:
        cc = math.cos(course)
        sc = math.sin(course)
        v = x[i, 2]
        hx[2] = v * cc
        hx[3] = v * sc
        H[2, 2] = cc
        H[3, 2] = sc
        H[2, 4] = -v * sc
        H[3, 4] = v * cc


@njit(inline="always")
def _ctra_measurement(x, i, length, params, hx, H):
    """CTRA's ``h(x)``, ``H`` (see :class:`~.base.Kernels`)."""
    _course_measurement(x, i, x[i, 4], hx, H)


class _ExtendedModel(MotionModel):
    """Shared measurement code: state ``[x, y, v, a, yaw, *]``, velocity heading ``_course``."""

    linear = False
    yaw_index = 4

    def _course(self, x: np.ndarray) -> np.ndarray:
        """(N,) direction of the ground velocity (rad)."""
        raise NotImplementedError

    def velocity(self, x):
        x = np.asarray(x, dtype=np.float64)
        c = x[:, 2] * np.exp(1j * self._course(x))
        return np.stack([c.real, c.imag], axis=-1)

    def _box_state(self, box7, vel):
        yaw = box7[:, 6]
        v = vel[:, 0] * np.cos(yaw) + vel[:, 1] * np.sin(yaw)
        x = np.zeros((box7.shape[0], 6))
        x[:, :2] = box7[:, :2]
        x[:, 2] = v
        x[:, 4] = yaw
        return x

    def h_and_H(self, x, length=None):
        x = np.asarray(x, dtype=np.float64)
        n = x.shape[0]
        if not self.measure_velocity:
            H = np.zeros((3, 6))
            H[0, 0] = H[1, 1] = H[2, 4] = 1.0
            return x[:, [0, 1, 4]], np.broadcast_to(H, (n, 3, 6))
        c = np.exp(1j * self._course(x))
        vc = x[:, 2] * c
        z = np.stack([x[:, 0], x[:, 1], vc.real, vc.imag, x[:, 4]], axis=-1)
        H = np.zeros((n, 5, 6))
        H[:, 0, 0] = H[:, 1, 1] = H[:, 4, 4] = 1.0
        # d(v e^{i course}) / d(v, yaw[, slip]) = e^{i course}, i v e^{i course}
        d = np.stack([c, 1j * vc], axis=-1)
        H[:, 2, [2, 4]] = d.real
        H[:, 3, [2, 4]] = d.imag
        if self._course_has_slip:
            H[:, 2, 5] = H[:, 2, 4]
            H[:, 3, 5] = H[:, 3, 4]
        return z, H

    _course_has_slip = False


@dataclass(frozen=True)
class CTRA(_ExtendedModel):
    """Constant turn rate and acceleration.

    State (S = 6): ``[x, y, v, a, yaw, w]``: position (m), signed speed along the heading
    (m/s), its rate (m/s^2), heading (rad) and yaw rate (rad/s). Over dt the heading turns by
    ``w dt``, the speed changes by ``a dt`` and the position moves by the exact integral of
    ``(v + a t) (cos, sin)(yaw + w t)`` (smooth as ``w -> 0``). Velocity output
    ``v (cos yaw, sin yaw)``. Process noise: white jerk ``jerk_std`` (m/s^3) and white yaw
    acceleration ``yaw_accel_std`` (rad/s^2), mapped through their first-order gains.
    Measurement ``[x, y, vx, vy, yaw]`` (or ``[x, y, yaw]``) with ``vx, vy = v (cos, sin)(yaw)``.
    New tracks: v = the detector velocity projected on the box heading, a = w = 0.
    """

    jerk_std: float = 2.0
    yaw_accel_std: float = 1.0
    init_accel_std: float = 2.0
    init_yaw_rate_std: float = 0.5

    name = "ctra"
    state_names = ("x", "y", "v", "a", "yaw", "yaw_rate")
    state_kinds = ("pos", "pos", "vel", "acc", "yaw", "turn")
    kernels = Kernels(_heading_speed, _ctra_transition, _ctra_measurement)

    def _course(self, x):
        return x[:, 4]

    def _init_std(self, vel_std):
        p, v = self.pos_std, vel_std
        return np.array([p, p, v, self.init_accel_std, self.yaw_std, self.init_yaw_rate_std])

    def f_and_F(self, x, dt, length=None):
        x = np.asarray(x, dtype=np.float64)
        T = as_dt(dt, x.shape[0])
        v, a, th, w = x[:, 2], x[:, 3], x[:, 4], x[:, 5]
        G = arc_integrals(w * T)
        e = np.exp(1j * th)
        D = e * (v * T * G[:, 0] + a * T * T * G[:, 1])
        # dD / d(v, a, yaw, w)
        dD = np.stack(
            [
                e * T * G[:, 0],
                e * T * T * G[:, 1],
                1j * D,
                1j * e * T * T * (v * G[:, 1] + a * T * G[:, 2]),
            ],
            axis=-1,
        )
        out, F = _step(x, T, D, dD, th + w * T)
        F[:, 4, 5] = T
        return out, F

    def _kinematic_Q(self, x, dt, length=None):
        x = np.asarray(x, dtype=np.float64)
        n = x.shape[0]
        T = as_dt(dt, n)
        e = np.exp(1j * x[:, 4])
        G = _jerk_gain(e, T, 2)
        pw = 1j * e * x[:, 2] * (T**3 / 6.0)  # yaw acceleration: position, yaw, yaw rate
        G[:, 0, 1], G[:, 1, 1], G[:, 4, 1], G[:, 5, 1] = pw.real, pw.imag, T * T / 2.0, T
        return white_input_noise(G, self.input_variances())

    def input_variances(self):
        return np.array([self.jerk_std**2, self.yaw_accel_std**2])
