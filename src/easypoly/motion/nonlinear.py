"""Extended (non-linear) motion models: CTRA and the kinematic Bicycle.

Both integrate their motion exactly over dt with the arc integrals of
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

__all__ = ["CTRA", "MIN_REAR_DISTANCE", "Bicycle"]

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
def _bicycle_transition(x, i, T, length, params, xo, F, G):
    """The Bicycle's step of ``T`` s (see :class:`~.base.Kernels`; ``params`` as
    :meth:`Bicycle.kernel_params`)."""
    T2 = 0.5 * T * T
    v = x[i, 2]
    a = x[i, 3]
    th = x[i, 4]
    b = x[i, 5]
    lr = max(params[0] * length, MIN_REAR_DISTANCE)
    max_slip = params[1]
    clipped = abs(b) >= max_slip
    if clipped:
        b = min(max(b, -max_slip), max_slip)
        xo[i, 5] = b
    s = v * T + a * T2
    k = math.sin(b) / lr
    dk = math.cos(b) / lr
    u = k * s
    g0, g1, _ = scalar_arc_integrals(u)
    e = complex(math.cos(th + b), math.sin(th + b))
    D = e * s * g0
    end = e * complex(math.cos(u), math.sin(u))
    d3 = 1j * D + 1j * e * s * s * g1 * dk
    F[4, 2] = k * T
    F[4, 3] = k * T2
    F[4, 5] = s * dk
    G[0, 1] = -e.imag * v * T2
    G[1, 1] = e.real * v * T2
    G[4, 1] = s * dk * (0.5 * T)
    G[4, 2] = T
    _turn_step(x, i, T, u, D, end * T, end * T2, d3, e, xo, F, G)
    if clipped:
        for r in range(F.shape[0]):
            F[r, 5] = 0.0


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


@njit(inline="always")
def _bicycle_measurement(x, i, length, params, hx, H):
    """The Bicycle's ``h(x)``, ``H`` (see :class:`~.base.Kernels`): the course includes the
    slip and the box centre lies ``params[2] * length`` behind the CoG."""
    _course_measurement(x, i, x[i, 4] + x[i, 5], hx, H)
    if hx.shape[0] == 5:
        H[2, 5] = H[2, 4]
        H[3, 5] = H[3, 4]
    cog = params[2]
    if cog != 0.0:
        d = cog * length
        cy = math.cos(x[i, 4])
        sy = math.sin(x[i, 4])
        hx[0] -= d * cy
        hx[1] -= d * sy
        H[0, 4] = d * sy
        H[1, 4] = -d * cy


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


@dataclass(frozen=True)
class Bicycle(_ExtendedModel):
    """Kinematic bicycle with the state's reference point at the centre of gravity (CoG).

    State (S = 6): ``[x, y, v, a, yaw, beta]``: CoG position (m), signed CoG speed (m/s), its
    rate (m/s^2), body heading (rad) and slip angle ``beta`` (rad), the angle between the CoG
    velocity and the body heading. The steering angle ``delta`` is not a state: it follows from
    ``tan(beta) = (l_r / L) tan(delta)`` (:meth:`steering_angle`); using ``beta`` keeps the
    state free of ``tan`` poles.

    Geometry, as the paper and Fast-Poly's code mean it, for a box of length ``l``: the
    wheelbase ``L = wheelbase_ratio * l`` is centred in the box; ``rear_ratio`` (the paper's
    "rear tire ratio", Fast-Poly's ``lf_r``) puts the CoG ``l_f = rear_ratio * L`` behind the
    front axle and ``l_r = (1 - rear_ratio) * L`` ahead of the rear axle, so the CoG lies
    ``(0.5 - rear_ratio) * L`` ahead of the box centre (:meth:`cog_offset`). The paper's 0.6 /
    0.3 give ``l_f = 0.18 l``, ``l_r = 0.42 l`` and a CoG 0.12 l ahead of the centre;
    Fast-Poly's 0.8 / 0.5 put the CoG at the centre with ``l_r = 0.4 l``. Boxes are measured
    and output at their centre: ``h`` and :meth:`center` move the CoG back by the offset.

    Motion over dt with constant beta: the CoG runs along a circle of curvature
    ``k = sin(beta) / l_r`` (yaw rate ``v sin(beta) / l_r``), covering the arc length
    ``s = v dt + a dt^2 / 2``; the heading turns by ``k s``. This is exact for any speed
    profile and smooth as ``beta -> 0``. With ``max_slip`` set, the prediction clips beta to
    ``[-max_slip, max_slip]`` (a steering limit; F is the Jacobian of the clipped map; None,
    as in Fast-Poly, never clips). Velocity output ``v (cos, sin)(yaw + beta)``.
    Process noise: white jerk ``jerk_std`` (m/s^3), white slip rate ``slip_rate_std``
    (rad/s) and a heading random walk ``yaw_rate_std`` (rad/s). Measurement
    ``[x, y, vx, vy, yaw]`` (or ``[x, y, yaw]``). Every dynamic method needs ``length`` (N,).
    """

    wheelbase_ratio: float = 0.6
    rear_ratio: float = 0.3
    jerk_std: float = 2.0
    slip_rate_std: float = 0.1
    yaw_rate_std: float = 0.2
    init_accel_std: float = 2.0
    init_slip_std: float = 0.05
    max_slip: float | None = 0.5

    name = "bicycle"
    state_names = ("x", "y", "v", "a", "yaw", "slip")
    state_kinds = ("pos", "pos", "vel", "acc", "yaw", "turn")
    _course_has_slip = True
    kernels = Kernels(_heading_speed, _bicycle_transition, _bicycle_measurement)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (
            self.wheelbase_ratio > 0.0
            and 0.0 <= self.rear_ratio < 1.0
            and (self.max_slip is None or self.max_slip > 0)
        ):
            raise ValueError(
                "Bicycle needs wheelbase_ratio > 0, 0 <= rear_ratio < 1 and max_slip > 0 (or "
                f"None), got {self.wheelbase_ratio}, {self.rear_ratio} and {self.max_slip}"
            )

    @property
    def rear_per_length(self) -> float:
        """``l_r / l``: the CoG-to-rear-axle distance per metre of box length."""
        return (1.0 - self.rear_ratio) * self.wheelbase_ratio

    @property
    def cog_per_length(self) -> float:
        """The CoG's offset ahead of the box centre per metre of box length (may be < 0)."""
        return (0.5 - self.rear_ratio) * self.wheelbase_ratio

    def kernel_params(self) -> np.ndarray:
        """``[l_r / l, max_slip (inf: unclipped), CoG offset / l]`` for the kernels."""
        limit = np.inf if self.max_slip is None else self.max_slip
        return np.array([self.rear_per_length, limit, self.cog_per_length])

    def needs_length(self, step: str) -> bool:
        return step == "predict" or self.cog_per_length != 0.0

    def _course(self, x):
        return x[:, 4] + x[:, 5]

    def _init_std(self, vel_std):
        p, v = self.pos_std, vel_std
        return np.array([p, p, v, self.init_accel_std, self.yaw_std, self.init_slip_std])

    def _box_state(self, box7, vel):
        x = super()._box_state(box7, vel)
        d = self.cog_offset(box7[:, 4])
        x[:, 0] += d * np.cos(box7[:, 6])
        x[:, 1] += d * np.sin(box7[:, 6])
        return x

    def rear_distance(self, length: np.ndarray) -> np.ndarray:
        """(N,) distance l_r (m) from the CoG to the rear axle, at least ``MIN_REAR_DISTANCE``
        (a degenerate zero-length box must not divide by zero)."""
        if length is None:
            raise ValueError("the Bicycle model needs the box length (length=...)")
        lr = self.rear_per_length * np.asarray(length, dtype=np.float64)
        return np.maximum(lr, MIN_REAR_DISTANCE)

    def cog_offset(self, length: np.ndarray) -> np.ndarray:
        """(N,) distance (m) of the CoG ahead of the box centre along the heading."""
        if length is None:
            raise ValueError("the Bicycle model needs the box length (length=...)")
        return self.cog_per_length * np.asarray(length, dtype=np.float64)

    def center(self, x: np.ndarray, length: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) BEV box centre: the CoG moved back by :meth:`cog_offset`."""
        x = np.asarray(x, dtype=np.float64)
        if self.cog_per_length == 0.0:
            return x[:, :2]
        d = self.cog_offset(length)
        out = np.empty((x.shape[0], 2))
        out[:, 0] = x[:, 0] - d * np.cos(x[:, 4])
        out[:, 1] = x[:, 1] - d * np.sin(x[:, 4])
        return out

    def h_and_H(self, x, length=None):
        z, H = super().h_and_H(x, length)
        if self.cog_per_length == 0.0:
            return z, H
        x = np.asarray(x, dtype=np.float64)
        d = self.cog_offset(length)
        c, s = np.cos(x[:, 4]), np.sin(x[:, 4])
        z[:, 0] -= d * c
        z[:, 1] -= d * s
        H = H.copy()
        H[:, 0, 4] += d * s
        H[:, 1, 4] -= d * c
        return z, H

    def steering_angle(self, x: np.ndarray) -> np.ndarray:
        """(N,) front-wheel steering angle delta (rad): ``tan(beta) = (l_r / L) tan(delta)``."""
        return np.arctan(np.tan(np.asarray(x)[:, 5]) / (1.0 - self.rear_ratio))

    def f_and_F(self, x, dt, length=None):
        x = np.asarray(x, dtype=np.float64)
        n = x.shape[0]
        T = as_dt(dt, n)
        lr = as_dt(self.rear_distance(length), n)
        v, a, th = x[:, 2], x[:, 3], x[:, 4]
        limit = np.inf if self.max_slip is None else self.max_slip
        b = np.clip(x[:, 5], -limit, limit)
        inside = np.abs(x[:, 5]) < limit  # d(clipped beta) / d(beta)
        s = v * T + 0.5 * a * T * T
        k = np.sin(b) / lr
        dk = np.cos(b) / lr  # dk / dbeta
        u = k * s
        G = arc_integrals(u)
        e = np.exp(1j * (th + b))
        D = e * s * G[:, 0]
        end = e * np.exp(1j * u)  # dD/ds: direction of travel at the end of the arc
        dD = np.stack(
            [end * T, end * (0.5 * T * T), 1j * D, 1j * D + 1j * e * s * s * G[:, 1] * dk],
            axis=-1,
        )
        out, F = _step(x, T, D, dD, th + u)
        out[:, 5] = b
        F[:, 4, 2] = k * T
        F[:, 4, 3] = k * (0.5 * T * T)
        F[:, 4, 5] = s * dk
        F[:, :, 5] *= inside[:, None]
        return out, F

    def _kinematic_Q(self, x, dt, length=None):
        x = np.asarray(x, dtype=np.float64)
        n = x.shape[0]
        T = as_dt(dt, n)
        lr = as_dt(self.rear_distance(length), n)
        v, a = x[:, 2], x[:, 3]
        limit = np.inf if self.max_slip is None else self.max_slip
        b = np.clip(x[:, 5], -limit, limit)
        s = v * T + 0.5 * a * T * T
        e = np.exp(1j * (x[:, 4] + b))
        G = _jerk_gain(e, T, 3)
        pb = 1j * e * v * (T * T / 2.0)  # slip rate: position, heading, slip
        G[:, 0, 1], G[:, 1, 1] = pb.real, pb.imag
        G[:, 4, 1], G[:, 5, 1] = s * np.cos(b) / lr * (T / 2.0), T
        G[:, 4, 2] = T  # heading random walk
        return white_input_noise(G, self.input_variances())

    def input_variances(self):
        return np.array([self.jerk_std**2, self.slip_rate_std**2, self.yaw_rate_std**2])
