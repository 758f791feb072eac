"""Batched Rauch-Tung-Striebel smoothing of scalar constant-velocity tracks, and angle unwrapping.

Every row of the (K, L) inputs is one independent 1D track (a coordinate or the heading of one
object) with state ``[p, v]``: ``p' = p + dt v`` with continuous white-acceleration noise of
spectral density ``q`` (``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``, consistent whatever the
steps, so the frame timestamps can vary) and measurements ``z = p + e``, ``e ~ N(0, r^2)``.
The recursion runs over the L time steps for all K rows at once; covariances are kept as their
three distinct entries.
"""

from __future__ import annotations

import numpy as np

from easypoly.boxes import wrap_angle


def rts_constant_velocity(
    z: np.ndarray,
    valid: np.ndarray,
    times: np.ndarray,
    accel_noise: np.ndarray,
    meas_std: np.ndarray,
    rate_prior_std: np.ndarray | float,
    length: np.ndarray | None = None,
    rate_prior: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed position and rate of K scalar tracks over L steps.

    Args:
        z: (K, L) measurements (read only where ``valid``).
        valid: (K, L) bool, a measurement at that step; ``valid[:, 0]`` must be True (the state
            starts at ``[z[:, 0], rate_prior]`` with covariance ``diag(r^2, rate_prior_std^2)``).
        times: (K, L) seconds, non-decreasing along each row's first ``length`` steps.
        accel_noise: (K,) sqrt of the white-acceleration spectral density (units / s^1.5: the
            rate's standard deviation grows by this over one second).
        meas_std: (K,) measurement standard deviation r (units) (> 0).
        rate_prior_std: (K,) or scalar, prior standard deviation of the rate (units / s).
        length: (K,) number of steps of each row (default L); later steps are padding (give
            them the row's last time), their outputs are meaningless and affect nothing else.
        rate_prior: (K,) or scalar, prior mean of the rate (units / s).

    Returns:
        ``(position, rate)``, both (K, L): the smoothed means ``E[p_j | z_0..z_{length-1}]``.
    """
    z = np.asarray(z, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    k, n = z.shape
    if valid.shape != (k, n) or np.shape(times) != (k, n):
        raise ValueError(f"z {z.shape}, valid {valid.shape} and times {np.shape(times)} differ")
    if k and n and not valid[:, 0].all():
        raise ValueError("every row needs a measurement at its first step")
    z = np.where(valid, z, 0.0)
    q = np.broadcast_to(np.square(np.asarray(accel_noise, dtype=np.float64)), (k,))
    r2 = np.broadcast_to(np.square(np.asarray(meas_std, dtype=np.float64)), (k,))
    inside = np.ones((k, n), dtype=bool) if length is None else np.arange(n) < length[:, None]
    dts = np.diff(np.asarray(times, dtype=np.float64), axis=1)
    # filtered (f) and predicted (p) means [p, v] and covariances [p00, p01, p11]; step 0 = prior
    xf = np.empty((n, 2, k))
    pf = np.empty((n, 3, k))
    xp = np.empty((n, 2, k))
    pp = np.empty((n, 3, k))
    xf[0] = z[:, 0], np.broadcast_to(np.asarray(rate_prior, dtype=np.float64), (k,))
    pf[0] = (
        r2,
        np.zeros(k),
        np.broadcast_to(np.square(np.asarray(rate_prior_std, dtype=np.float64)), (k,)),
    )
    for j in range(1, n):
        dt = dts[:, j - 1]
        (x0, x1), (p00, p01, p11) = xf[j - 1], pf[j - 1]
        a0 = x0 + dt * x1
        # products, not powers: the output must not depend on the process that ran the scene,
        # and ``dt**3`` differed in the last bit between serial and process-pool runs
        b00 = p00 + dt * (2.0 * p01 + dt * p11) + q * (dt * dt * dt) / 3.0
        b01 = p01 + dt * p11 + q * (dt * dt) / 2.0
        b11 = p11 + q * dt
        xp[j] = a0, x1
        pp[j] = b00, b01, b11
        s = b00 + r2
        g0, g1 = b00 / s, b01 / s
        y = z[:, j] - a0
        m = valid[:, j]
        xf[j] = np.where(m, a0 + g0 * y, a0), np.where(m, x1 + g1 * y, x1)
        pf[j] = (
            np.where(m, b00 - g0 * b00, b00),
            np.where(m, b01 - g0 * b01, b01),
            np.where(m, b11 - g1 * b01, b11),
        )
    pos = np.empty((n, k))
    rate = np.empty((n, k))
    if n:
        pos[-1], rate[-1] = xf[-1]
    for j in range(n - 2, -1, -1):
        dt = dts[:, j]
        p00, p01, p11 = pf[j]
        b00, b01, b11 = pp[j + 1]
        # C = P_f F^T P_p^-1 with F = [[1, dt], [0, 1]]
        a00, a01, a10, a11 = p00 + dt * p01, p01, p01 + dt * p11, p11
        det = b00 * b11 - b01 * b01
        c00 = (a00 * b11 - a01 * b01) / det
        c01 = (a01 * b00 - a00 * b01) / det
        c10 = (a10 * b11 - a11 * b01) / det
        c11 = (a11 * b00 - a10 * b01) / det
        e0 = pos[j + 1] - xp[j + 1, 0]
        e1 = rate[j + 1] - xp[j + 1, 1]
        nxt = inside[:, j + 1]
        pos[j] = np.where(nxt, xf[j, 0] + c00 * e0 + c01 * e1, xf[j, 0])
        rate[j] = np.where(nxt, xf[j, 1] + c10 * e0 + c11 * e1, xf[j, 1])
    return pos.T, rate.T


def unwrap_masked(angle: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(K, L) angles (rad) unwrapped along each row through its valid entries.

    Consecutive valid angles differ by their shortest arc, so a heading crossing +-pi stays
    continuous; an invalid entry takes the previous valid one's unwrapped value.
    ``valid[:, 0]`` must be True.
    """
    angle = np.asarray(angle, dtype=np.float64)
    if angle.shape[1] == 0:
        return angle.copy()
    last = np.maximum.accumulate(np.where(valid, np.arange(angle.shape[1]), 0), axis=1)
    held = np.take_along_axis(angle, last, axis=1)
    steps = wrap_angle(np.diff(held, axis=1))
    return held[:, :1] + np.concatenate([np.zeros((len(held), 1)), np.cumsum(steps, axis=1)], 1)
