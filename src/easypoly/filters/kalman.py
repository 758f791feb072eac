"""Batched linear / extended Kalman filter with the confidence-weighted (DMM) update.

All functions take the arrays of every track of one group at once: ``x`` (N, S), ``P``
(N, S, S), measurements ``z`` (N, M). The same code serves the linear and the extended filter:
a linear model's Jacobians are just constant. The update is in Joseph form,

    x = x- + w K r,    P = (I - w K H) P- (I - w K H)^T + w^2 K R K^T,

with ``K = P- H^T (H P- H^T + R)^-1``, ``r = z - h(x-)`` and the detection confidence ``w``
(the paper's eq. XK / PK); ``w = 1`` is the standard Joseph-form update.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from easypoly.motion.base import MotionModel

__all__ = ["UpdateResult", "gain_update", "innovation", "predict", "update"]


class UpdateResult(NamedTuple):
    """Output of :func:`update`: states (N, S), covariances (N, S, S), residuals (N, M)."""

    x: np.ndarray
    P: np.ndarray
    residual: np.ndarray


def _sym(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.swapaxes(-1, -2))


def predict(
    model: MotionModel,
    x: np.ndarray,
    P: np.ndarray,
    dt: float | np.ndarray,
    q_scale: np.ndarray | None = None,
    *,
    length: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Propagate N tracks by ``dt`` (scalar or (N,) s): ``x = f(x)``, ``P = F P F^T + s Q``.

    ``q_scale`` (N,) multiplies each track's Q (adaptive process noise); ``length`` (N,) box
    lengths for models that need them (Bicycle). Returns new arrays; inputs are not modified.
    """
    x = np.asarray(x, dtype=np.float64)
    xp, F = model.f_and_F(x, dt, length)
    Q = model.Q(x, dt, length)
    if q_scale is not None:
        Q = Q * np.asarray(q_scale, dtype=np.float64)[:, None, None]
    return xp, _sym(F @ P @ F.swapaxes(-1, -2) + Q)


def innovation(
    model: MotionModel,
    x: np.ndarray,
    z: np.ndarray,
    flip_heading: bool = False,
    length: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Residual ``r = z - h(x)`` (N, M) with the heading component wrapped to [-pi, pi), and the
    measurement Jacobian H ((M, S) or (N, M, S)); ``length`` (N,) box lengths (Bicycle).

    With ``flip_heading``, a measured heading more than pi/2 away from the predicted one is
    taken as the detector's front/back confusion and turned by pi before the update.
    """
    hx, H = model.h_and_H(np.asarray(x, dtype=np.float64), length)
    r = np.asarray(z, dtype=np.float64) - hx
    j = model.yaw_meas_index
    ry = (r[:, j] + np.pi) % (2.0 * np.pi) - np.pi
    if flip_heading:
        ry = np.where(np.abs(ry) > 0.5 * np.pi, ry - np.copysign(np.pi, ry), ry)
    r[:, j] = ry
    return r, H


def gain_update(
    model: MotionModel,
    x: np.ndarray,
    P: np.ndarray,
    residual: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    weight: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The Joseph-form, confidence-weighted update from a precomputed residual (N, M), Jacobian H
    and noise R ((M, M) or (N, M, M)); ``weight`` (N,) in [0, 1], None = 1."""
    Ht = H.swapaxes(-1, -2)
    PHt = P @ Ht
    S = H @ PHt + R
    K = np.linalg.solve(S, PHt.swapaxes(-1, -2)).swapaxes(-1, -2)  # P H^T S^-1, S symmetric
    if weight is not None:
        K = K * np.asarray(weight, dtype=np.float64)[:, None, None]
    A = np.eye(P.shape[-1]) - K @ H
    Pn = A @ P @ A.swapaxes(-1, -2) + K @ R @ K.swapaxes(-1, -2)
    xn = x + np.einsum("nsm,nm->ns", K, residual)
    y = model.yaw_index
    xn[:, y] = (xn[:, y] + np.pi) % (2.0 * np.pi) - np.pi
    return xn, _sym(Pn)


def update(
    model: MotionModel,
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    R: np.ndarray | None = None,
    weight: np.ndarray | None = None,
    *,
    r_scale: np.ndarray | None = None,
    flip_heading: bool = False,
    length: np.ndarray | None = None,
) -> UpdateResult:
    """Update N tracks with their matched measurements z (N, M).

    ``R``: (M, M) or (N, M, M), default ``model.R``; ``r_scale`` (N,) multiplies it per track
    (adaptive measurement noise); ``weight`` (N,) detection confidences for the DMM update
    (None = standard update); ``length`` (N,) box lengths (Bicycle). Returns
    :class:`UpdateResult` with the residual before the update (heading wrapped and, with
    ``flip_heading``, flip-corrected).
    """
    x = np.asarray(x, dtype=np.float64)
    R = model.R if R is None else np.asarray(R, dtype=np.float64)
    if r_scale is not None:
        R = R * np.asarray(r_scale, dtype=np.float64)[:, None, None]
    r, H = innovation(model, x, z, flip_heading, length)
    xn, Pn = gain_update(model, x, P, r, H, R, weight)
    return UpdateResult(xn, Pn, r)
