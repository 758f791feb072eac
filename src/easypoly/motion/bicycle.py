"""The kinematic Bicycle motion model (CoG state, slip angle), exact over dt, with its kernels.

An extended model like CTRA (:mod:`easypoly.motion.nonlinear`: shared measurement code, the
exact turn step); its geometry follows the paper and Fast-Poly's code (see :class:`Bicycle`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from easypoly._numba import njit
from easypoly.motion.base import (
    Kernels,
    arc_integrals,
    as_dt,
    scalar_arc_integrals,
    white_input_noise,
)
from easypoly.motion.nonlinear import (
    MIN_REAR_DISTANCE,
    _course_measurement,
    _ExtendedModel,
    _heading_speed,
    _jerk_gain,
    _step,
    _turn_step,
)

__all__ = ["Bicycle"]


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
