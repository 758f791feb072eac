"""Linear motion models: constant velocity (CV) and constant acceleration (CA).

For a linear model ``F(dt) = sum_p dt^p F_p`` and the noise gain ``G(dt) = sum_p dt^p G_p``
are polynomials in dt with constant matrix coefficients, so a batch costs a few tensordots.
The process noise is ``Q = G diag(sigma^2) G^T`` (piecewise-constant white noise inputs).
CV and CA also carry the scalar kernels of the filters' numba path (:class:`~.base.Kernels`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from easypoly._numba import njit
from easypoly.boxes import wrap_angle
from easypoly.motion.base import Kernels, MotionModel, as_dt, white_input_noise

__all__ = ["CA", "CV", "CVBox"]


def _poly(dt: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """sum_p dt^p coef[p] for each track: (N,) x (P, A, B) -> (N, A, B)."""
    return np.tensordot(np.power.outer(dt, np.arange(coef.shape[0])), coef, axes=1)


class _LinearModel(MotionModel):
    """Shared code of CV and CA; subclasses set the polynomial coefficients."""

    linear = True
    _F_COEF: np.ndarray  # (P, S, S)
    _G_COEF: np.ndarray  # (P, S, I)

    def _meas_index(self) -> list[int]:
        y = self.yaw_index
        return [0, 1, 2, 3, y] if self.measure_velocity else [0, 1, y]

    def f_and_F(self, x, dt, length=None):
        x = np.asarray(x, dtype=np.float64)
        F = _poly(as_dt(dt, x.shape[0]), self._F_COEF)
        out = np.einsum("nij,nj->ni", F, x)
        out[:, self.yaw_index] = wrap_angle(out[:, self.yaw_index])
        return out, F

    def _kinematic_Q(self, x, dt, length=None):
        G = _poly(as_dt(dt, np.shape(x)[0]), self._G_COEF)
        return white_input_noise(G, self.input_variances())

    def h_and_H(self, x, length=None):
        idx = self._meas_index()
        return np.asarray(x, dtype=np.float64)[:, idx], np.eye(self.state_dim)[idx]

    def velocity(self, x):
        return np.asarray(x)[:, 2:4]


@njit(inline="always")
def _planar_speed(x, i):
    """Ground speed (m/s) of track ``i`` of states (N, S) with vx, vy at 2, 3."""
    return math.sqrt(x[i, 2] * x[i, 2] + x[i, 3] * x[i, 3])


@njit(inline="always")
def _linear_measurement(x, i, length, params, hx, H):
    """``h(x)``, ``H`` of CV and CA (heading last in the state): ``[x, y, (vx, vy,) yaw]``."""
    M = hx.shape[0]
    yaw = x.shape[1] - 1
    H[0, 0] = 1.0
    H[1, 1] = 1.0
    hx[0] = x[i, 0]
    hx[1] = x[i, 1]
    H[M - 1, yaw] = 1.0
    hx[M - 1] = x[i, yaw]
    if M == 5:
        H[2, 2] = 1.0
        H[3, 3] = 1.0
        hx[2] = x[i, 2]
        hx[3] = x[i, 3]


@njit(inline="always")
def _cv_transition(x, i, T, length, params, xo, F, G):
    """CV's step of ``T`` s (see :class:`~.base.Kernels`); inputs ax, ay, yaw rate."""
    T2 = 0.5 * T * T
    xo[i, 0] = x[i, 0] + x[i, 2] * T
    xo[i, 1] = x[i, 1] + x[i, 3] * T
    F[0, 2] = T
    F[1, 3] = T
    G[0, 0] = T2
    G[2, 0] = T
    G[1, 1] = T2
    G[3, 1] = T
    G[4, 2] = T


@njit(inline="always")
def _ca_transition(x, i, T, length, params, xo, F, G):
    """CA's step of ``T`` s (see :class:`~.base.Kernels`); inputs jerk x, jerk y, yaw rate."""
    T2 = 0.5 * T * T
    T3 = T * T * T / 6.0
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


def _cv_coefficients() -> tuple[np.ndarray, np.ndarray]:
    F = np.zeros((2, 5, 5))
    F[0] = np.eye(5)
    F[1, 0, 2] = F[1, 1, 3] = 1.0
    # inputs: ax, ay (m/s^2), yaw rate (rad/s)
    G = np.zeros((3, 5, 3))
    G[1, 2, 0] = G[1, 3, 1] = G[1, 4, 2] = 1.0
    G[2, 0, 0] = G[2, 1, 1] = 0.5
    return F, G


def _ca_coefficients() -> tuple[np.ndarray, np.ndarray]:
    A = np.zeros((7, 7))
    A[0, 2] = A[1, 3] = A[2, 4] = A[3, 5] = 1.0
    F = np.stack([np.eye(7), A, 0.5 * A @ A])
    # inputs: jerk x, jerk y (m/s^3), yaw rate (rad/s)
    G = np.zeros((4, 7, 3))
    G[1, 4, 0] = G[1, 5, 1] = G[1, 6, 2] = 1.0
    G[2, 2, 0] = G[2, 3, 1] = 0.5
    G[3, 0, 0] = G[3, 1, 1] = 1.0 / 6.0
    return F, G


_CV_F, _CV_G = _cv_coefficients()
_CA_F, _CA_G = _ca_coefficients()


@dataclass(frozen=True)
class CV(_LinearModel):
    """Constant velocity. State (S = 5): ``[x, y, vx, vy, yaw]`` (m, m, m/s, m/s, rad).

    ``x' = x + vx dt``, ``y' = y + vy dt``, velocity and yaw constant. Process noise: white
    acceleration ``accel_std`` (m/s^2) on each axis and a yaw random walk ``yaw_rate_std``
    (rad/s). Measurement ``[x, y, vx, vy, yaw]`` or ``[x, y, yaw]`` (see ``measure_velocity``);
    ``pos_std``, ``vel_std``, ``yaw_std`` give the default R. New tracks: position and yaw
    from the box, velocity from the detector (std ``vel_std``) or 0 (std
    ``init_vel_std_unknown``).
    """

    accel_std: float = 2.0
    yaw_rate_std: float = 0.5

    name = "cv"
    state_names = ("x", "y", "vx", "vy", "yaw")
    state_kinds = ("pos", "pos", "vel", "vel", "yaw")
    yaw_index = 4
    kernels = Kernels(_planar_speed, _cv_transition, _linear_measurement)
    _F_COEF = _CV_F
    _G_COEF = _CV_G

    def input_variances(self):
        return np.array([self.accel_std**2, self.accel_std**2, self.yaw_rate_std**2])

    def _box_state(self, box7, vel):
        return np.concatenate([box7[:, :2], vel, box7[:, 6:7]], axis=1)

    def _init_std(self, vel_std):
        return np.array([self.pos_std, self.pos_std, vel_std, vel_std, self.yaw_std])


@dataclass(frozen=True)
class CA(_LinearModel):
    """Constant acceleration. State (S = 7): ``[x, y, vx, vy, ax, ay, yaw]`` (m, m/s, m/s^2, rad).

    ``p' = p + v dt + a dt^2 / 2``, ``v' = v + a dt``, acceleration and yaw constant. Process
    noise: white jerk ``jerk_std`` (m/s^3) per axis and a yaw random walk ``yaw_rate_std``.
    Measurement and R as for :class:`CV`; new tracks start with zero acceleration (std
    ``init_accel_std``).
    """

    jerk_std: float = 2.0
    yaw_rate_std: float = 0.5
    init_accel_std: float = 2.0

    name = "ca"
    state_names = ("x", "y", "vx", "vy", "ax", "ay", "yaw")
    state_kinds = ("pos", "pos", "vel", "vel", "acc", "acc", "yaw")
    yaw_index = 6
    kernels = Kernels(_planar_speed, _ca_transition, _linear_measurement)
    _F_COEF = _CA_F
    _G_COEF = _CA_G

    def input_variances(self):
        return np.array([self.jerk_std**2, self.jerk_std**2, self.yaw_rate_std**2])

    def _box_state(self, box7, vel):
        zeros = np.zeros((box7.shape[0], 2))
        return np.concatenate([box7[:, :2], vel, zeros, box7[:, 6:7]], axis=1)

    def _init_std(self, vel_std):
        v, a = vel_std, self.init_accel_std
        return np.array([self.pos_std, self.pos_std, v, v, a, a, self.yaw_std])


def _cv_box_coefficients() -> tuple[np.ndarray, np.ndarray]:
    F = np.zeros((2, 10, 10))
    F[0] = np.eye(10)
    F[1, 0, 2] = F[1, 1, 3] = F[1, 5, 6] = 1.0
    # inputs: ax, ay, az (m/s^2), yaw rate (rad/s), w, l, h rates (m/s)
    G = np.zeros((3, 10, 7))
    G[1, 2, 0] = G[1, 3, 1] = G[1, 6, 2] = G[1, 4, 3] = 1.0
    G[1, 7, 4] = G[1, 8, 5] = G[1, 9, 6] = 1.0
    G[2, 0, 0] = G[2, 1, 1] = G[2, 5, 2] = 0.5
    return F, G


_CV_BOX_F, _CV_BOX_G = _cv_box_coefficients()


@dataclass(frozen=True)
class CVBox(_LinearModel):
    """Constant velocity in 3D with the box size in the state: AB3DMOT's Kalman filter. State
    (S = 10): ``[x, y, vx, vy, yaw, z, vz, w, l, h]`` (the first five as in :class:`CV`).

    x, y, z move at constant velocity; yaw, w, l, h are random walks. The box's z, w, l, h come
    from the state (``box_size``), not from the size filter; the state's z is that of the point
    ``z_ref_offset`` x h below the box centre (0: the centre; 0.5: the bottom, which AB3DMOT
    filters, KITTI's box location). Process noise: white acceleration
    ``accel_std`` on x, y and ``z_accel_std`` on z (m/s^2), ``yaw_rate_std`` (rad/s),
    ``size_rate_std`` (m/s) on each size. Measurement ``[x, y, z, w, l, h, yaw]`` (with
    ``measure_velocity``: ``[x, y, vx, vy, z, w, l, h, yaw]``); default R from ``pos_std`` (x, y,
    z), ``vel_std``, ``size_std``, ``yaw_std``. New tracks: box from the detection, vertical
    velocity 0 (std ``init_vel_std_unknown``).
    """

    accel_std: float = 2.0
    z_accel_std: float = 0.5
    yaw_rate_std: float = 0.5
    size_rate_std: float = 0.1
    size_std: float = 0.2
    z_ref_offset: float = 0.0

    name = "cv_box"
    state_names = ("x", "y", "vx", "vy", "yaw", "z", "vz", "w", "l", "h")
    state_kinds = ("pos", "pos", "vel", "vel", "yaw", "pos", "vel", "size", "size", "size")
    yaw_index = 4
    filters_box = True
    _F_COEF = _CV_BOX_F
    _G_COEF = _CV_BOX_G

    def _meas_index(self) -> list[int]:
        return [0, 1, 2, 3, 5, 7, 8, 9, 4] if self.measure_velocity else [0, 1, 5, 7, 8, 9, 4]

    @property
    def meas_names(self) -> tuple[str, ...]:
        return tuple(self.state_names[i] for i in self._meas_index())

    @property
    def meas_kinds(self) -> tuple[str, ...]:
        return tuple(self.state_kinds[i] for i in self._meas_index())

    @property
    def meas_dim(self) -> int:
        return len(self._meas_index())

    @property
    def R(self) -> np.ndarray:
        fixed = self.fixed_variances("r")
        if fixed is not None:
            return np.diag(fixed)
        std = {"pos": self.pos_std, "vel": self.vel_std, "yaw": self.yaw_std}
        std["size"] = self.size_std
        return np.diag([std[k] ** 2 for k in self.meas_kinds])

    def box_size(self, x):
        x = np.asarray(x)
        return np.stack([x[:, 5] + self.z_ref_offset * x[:, 9], x[:, 7], x[:, 8], x[:, 9]], 1)

    def measurement(self, box7, velocity=None):
        box7 = np.array(box7, dtype=np.float64)
        box7[:, 2] -= self.z_ref_offset * box7[:, 5]
        if not self.measure_velocity:
            return box7
        if velocity is None:
            raise ValueError(f"{self.name}: measure_velocity is set but no velocity was given")
        return np.concatenate([box7[:, :2], velocity, box7[:, 2:]], axis=1)

    def input_variances(self):
        a, z, y, s = (
            self.accel_std**2,
            self.z_accel_std**2,
            self.yaw_rate_std**2,
            self.size_rate_std**2,
        )
        return np.array([a, a, z, y, s, s, s])

    def _box_state(self, box7, vel):
        zeros = np.zeros((box7.shape[0], 1))
        z = box7[:, 2:3] - self.z_ref_offset * box7[:, 5:6]
        return np.concatenate([box7[:, :2], vel, box7[:, 6:7], z, zeros, box7[:, 3:6]], 1)

    def _init_std(self, vel_std):
        p, s = self.pos_std, self.size_std
        vz = self.init_vel_std_unknown
        return np.array([p, p, vel_std, vel_std, self.yaw_std, p, vz, s, s, s])
