"""Adaptive noise (DMM) and the per-group filter that composes predict/update with it.

Each track carries two scale factors, ``q_scale`` and ``r_scale`` (N,), that multiply its
model's Q and R. Per the paper (eq. R, Q): R is scaled by ``r_decrease`` (0.9) when the
Euclidean norm of the measurement residual is below ``r_low`` (1.0) and by ``r_increase``
(1.1) above ``r_high`` (5.0); Q by ``q_decrease`` below the speed ``q_low`` (1.0 m/s) and by
``q_increase`` above ``q_high`` (10.0 m/s); the speed is the model's real ground speed
(:meth:`~easypoly.motion.base.MotionModel.speed`), where the paper reads the first two state
components, "assumed to be velocity components". Applied every step, ``R_new = 0.9 R``
compounds without limit over a long track (0.9^50 ~ 0.005); here the scales are clamped to
``[scale_min, scale_max]`` (default [0.1, 10]; None disables a bound), so a track can at most
trust or doubt its model ten times more than configured. With ``accumulate=False`` the factors
do not compound: each step scales the configured R and Q by that step's factor alone (0.9, 1
or 1.1), the literal reading of the paper's "R is the original measurement noise covariance".

Order inside a step: the residual norm (or the speed of the state before prediction) first
updates the scale, and the updated scale is used in that same update (prediction).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, field, fields

import numpy as np

from easypoly import _numba
from easypoly.filters import _kernels
from easypoly.filters.kalman import UpdateResult, gain_update, innovation, predict
from easypoly.motion.base import MotionModel, as_dt

__all__ = ["AdaptiveNoise", "TrackFilter", "warm_up"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AdaptiveNoise:
    """Factors and thresholds of the adaptive R and Q (paper defaults) and the scale clamp."""

    r_decrease: float = 0.9
    r_increase: float = 1.1
    r_low: float = 1.0
    r_high: float = 5.0
    q_decrease: float = 0.9
    q_increase: float = 1.1
    q_low: float = 1.0
    q_high: float = 10.0
    scale_min: float | None = 0.1
    scale_max: float | None = 10.0
    accumulate: bool = True

    def __post_init__(self) -> None:
        factors = (self.r_decrease, self.r_increase, self.q_decrease, self.q_increase)
        if min(factors) <= 0.0:
            raise ValueError(f"AdaptiveNoise factors must be > 0, got {factors}")
        if self.r_low > self.r_high or self.q_low > self.q_high:
            raise ValueError("AdaptiveNoise thresholds need r_low <= r_high and q_low <= q_high")
        lo, hi = self.scale_min, self.scale_max
        if (lo is not None and lo <= 0.0) or (lo is not None and hi is not None and lo > hi):
            raise ValueError(
                f"AdaptiveNoise clamp needs 0 < scale_min <= scale_max, got {lo}, {hi}"
            )

    def _step(self, scale, metric, low, high, down, up) -> np.ndarray:
        factor = np.where(metric < low, down, np.where(metric > high, up, 1.0))
        base = np.asarray(scale, dtype=np.float64) if self.accumulate else 1.0
        out = base * factor
        if self.scale_min is not None or self.scale_max is not None:
            out = np.clip(out, self.scale_min, self.scale_max)
        return out

    def adapt_r(self, r_scale: np.ndarray, residual: np.ndarray) -> np.ndarray:
        """New (N,) R scales from residuals (N, M) (Euclidean norm over all components)."""
        norm = np.sqrt(np.einsum("nm,nm->n", residual, residual))
        return self._step(r_scale, norm, self.r_low, self.r_high, self.r_decrease, self.r_increase)

    def adapt_q(self, q_scale: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """New (N,) Q scales from ground speeds (N,) in m/s."""
        return self._step(q_scale, speed, self.q_low, self.q_high, self.q_decrease, self.q_increase)


@dataclass(frozen=True)
class TrackFilter:
    """The filter of one class group: a motion model plus the DMM switches.

    ``confidence_weighting``: weight the update by the detection score (paper eq. XK/PK),
    ``w = weight_floor + (1 - weight_floor) * score`` (``weight_floor`` 0: the paper's w = score);
    ``adaptive``: adaptive R/Q (None = fixed noise, scales passed through unchanged);
    ``flip_heading``: correct measured headings that are off by more than pi/2 by pi;
    ``use_numba``: run the fused kernels of :mod:`easypoly.filters._kernels` (one call per
    group and step) instead of the vectorised numpy path; None = when numba is available.
    Both give the same results (to rounding). The kernels run the models whose class sets
    scalar kernels (:class:`easypoly.motion.Kernels`: the built-in CV, CA, CTRA and Bicycle,
    or a user's); the others (CVBox, a subclass that sets none, a user's model without them)
    take the numpy path. Methods are pure: they return new arrays (scales included).
    """

    model: MotionModel
    confidence_weighting: bool = True
    adaptive: AdaptiveNoise | None = field(default_factory=AdaptiveNoise)
    weight_floor: float = 0.0
    flip_heading: bool = True
    use_numba: bool | None = None
    _spec: tuple | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.weight_floor <= 1.0:
            raise ValueError(
                f"TrackFilter.weight_floor must lie in [0, 1], got {self.weight_floor}"
            )
        if not _kernels.has_kernel(self.model):
            if self.use_numba:
                raise ValueError(f"no numba kernel for motion model {self.model.name!r}")
            if not type(self.model).__module__.startswith("easypoly."):
                _note_numpy_path(type(self.model))
            object.__setattr__(self, "_spec", None)
            return
        model = self.model
        var = np.ascontiguousarray(model.input_variances(), dtype=np.float64)
        qdiag = model.fixed_variances("q")
        an = self.adaptive if self.adaptive is not None else AdaptiveNoise()
        on = self.adaptive is not None
        clamp = (an.scale_min, an.scale_max)
        spec = (
            *_kernels.specialised(type(model), var.shape[0]),
            var,
            np.zeros(0) if qdiag is None else qdiag,
            np.ascontiguousarray(model.kernel_params(), dtype=np.float64),
            model.needs_length("predict"),
            model.needs_length("update"),
            model.yaw_index,
            model.yaw_meas_index,
            _kernels.adapt_array(
                on, an.q_decrease, an.q_increase, an.q_low, an.q_high, *clamp, an.accumulate
            ),
            _kernels.adapt_array(
                on, an.r_decrease, an.r_increase, an.r_low, an.r_high, *clamp, an.accumulate
            ),
            model.R[None],
        )
        object.__setattr__(self, "_spec", spec)

    def __reduce__(self):
        """Pickles by the fields (the bound kernels are rebuilt)."""
        kwargs = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        return functools.partial(type(self), **kwargs), ()

    def _kernels_on(self) -> bool:
        if self._spec is None:  # a model without a kernel
            return False
        return _numba.enabled() if self.use_numba is None else self.use_numba

    def init(
        self, box7: np.ndarray, velocity: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """New tracks: ``x, P, q_scale, r_scale`` (scales start at 1)."""
        x, P = self.model.init_state(box7, velocity)
        ones = np.ones(x.shape[0])
        return x, P, ones, ones.copy()

    def predict(
        self,
        x: np.ndarray,
        P: np.ndarray,
        dt: float | np.ndarray,
        q_scale: np.ndarray,
        length: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, P, q_scale)`` after ``dt`` seconds (scalar or (N,))."""
        if self._kernels_on():
            return self._predict_kernel(x, P, dt, q_scale, length)
        if self.adaptive is not None:
            q_scale = self.adaptive.adapt_q(q_scale, self.model.speed(x))
        x, P = predict(self.model, x, P, dt, q_scale, length=length)
        return x, P, q_scale

    def update(
        self,
        x: np.ndarray,
        P: np.ndarray,
        z: np.ndarray,
        score: np.ndarray,
        r_scale: np.ndarray,
        R: np.ndarray | None = None,
        length: np.ndarray | None = None,
    ) -> tuple[UpdateResult, np.ndarray]:
        """Update with measurements z (N, M) of confidence ``score`` (N,); returns
        ``(UpdateResult(x, P, residual), r_scale)``. ``R`` defaults to ``model.R``; ``length``
        (N,) box lengths (Bicycle). Scores are clipped to [0, 1] for the DMM weight, so raw
        detector logits cannot over-correct."""
        score = np.clip(np.asarray(score, dtype=np.float64), 0.0, 1.0)
        if self._kernels_on():
            return self._update_kernel(x, P, z, score, r_scale, R, length)
        x = np.asarray(x, dtype=np.float64)
        r, H = innovation(self.model, x, z, self.flip_heading, length)
        if self.adaptive is not None:
            r_scale = self.adaptive.adapt_r(r_scale, r)
        R = self.model.R if R is None else np.asarray(R, dtype=np.float64)
        R = R * np.asarray(r_scale, dtype=np.float64)[:, None, None]
        xn, Pn = gain_update(self.model, x, P, r, H, R, self._weight(score))
        return UpdateResult(xn, Pn, r), r_scale

    def _weight(self, score: np.ndarray) -> np.ndarray | None:
        """(N,) DMM update weights from scores in [0, 1] (None: unweighted)."""
        if not self.confidence_weighting:
            return None
        return self.weight_floor + (1.0 - self.weight_floor) * score

    def _predict_kernel(self, x, P, dt, q_scale, length):
        kernel, _, var, qdiag, params, needs_length, _, yaw, _, adapt_q, _, _ = self._spec
        model = self.model
        S = model.state_dim
        x = np.ascontiguousarray(x, dtype=np.float64)
        n = x.shape[0]
        P = np.ascontiguousarray(P, dtype=np.float64)
        q_scale = np.ascontiguousarray(q_scale, dtype=np.float64)
        _check_shapes(model.name, x=(x, (n, S)), P=(P, (n, S, S)), q_scale=(q_scale, (n,)))
        length = _lengths(model, length, n) if needs_length else _EMPTY
        xo, Po, qo = np.empty_like(x), np.empty_like(P), np.empty(n)
        kernel(
            x,
            P,
            as_dt(dt, n),
            q_scale,
            length,
            params,
            var,
            qdiag,
            yaw,
            adapt_q,
            xo,
            Po,
            qo,
        )
        return xo, Po, qo

    def _update_kernel(self, x, P, z, score, r_scale, R, length):
        _, kernel, _, _, params, _, needs_length, yaw, yaw_meas, _, adapt_r, R0 = self._spec
        model = self.model
        S, M = model.state_dim, model.meas_dim
        x = np.ascontiguousarray(x, dtype=np.float64)
        n = x.shape[0]
        P = np.ascontiguousarray(P, dtype=np.float64)
        z = np.ascontiguousarray(z, dtype=np.float64)
        r_scale = np.ascontiguousarray(r_scale, dtype=np.float64)
        if R is None:
            R = R0
        else:
            R = np.asarray(R, dtype=np.float64)
            R = np.ascontiguousarray(R[None] if R.ndim == 2 else R)
        w = self._weight(score)
        w = np.ones(n) if w is None else np.ascontiguousarray(w)
        _check_shapes(
            model.name,
            x=(x, (n, S)),
            P=(P, (n, S, S)),
            z=(z, (n, M)),
            score=(w, (n,)),
            r_scale=(r_scale, (n,)),
            R=(R, (R.shape[0] if R.shape[0] in (1, n) else n, M, M)),
        )
        xo, Po, ro, rso = np.empty_like(x), np.empty_like(P), np.empty((n, M)), np.empty(n)
        length = _lengths(model, length, n) if needs_length else _EMPTY
        kernel(
            x,
            P,
            z,
            R,
            w,
            r_scale,
            length,
            params,
            yaw,
            yaw_meas,
            self.flip_heading,
            adapt_r,
            xo,
            Po,
            ro,
            rso,
        )
        return UpdateResult(xo, Po, ro), rso


@functools.cache
def _note_numpy_path(cls: type) -> None:
    """Log once per class that a motion model from outside the package runs on numpy."""
    log.info(
        "motion model %s.%s has no numba kernel: its tracks are filtered on the numpy path",
        cls.__module__,
        cls.__qualname__,
    )


def warm_up() -> None:
    """Compile (or load from numba's cache) the predict/update kernels now, so that the first
    tracked frame does not pay for it; a no-op without numba. Times land in
    ``easypoly._numba.compile_seconds``."""
    if not _numba.enabled():
        return
    from easypoly.motion import CV

    tf = TrackFilter(CV(), use_numba=True)
    x, P, q, r = tf.init(np.zeros((1, 7)), np.zeros((1, 2)))
    x, P, q = tf.predict(x, P, 0.5, q)
    tf.update(x, P, tf.model.h(x), np.ones(1), r)


def _lengths(model: MotionModel, length, n: int) -> np.ndarray:
    """(N,) box lengths for a kernel that reads them."""
    if length is None:
        raise ValueError(f"the {type(model).__name__} model needs the box length (length=...)")
    return as_dt(length, n)


def _check_shapes(model: str, **arrays: tuple[np.ndarray, tuple[int, ...]]) -> None:
    """The kernels index without bounds checks: refuse arrays of the wrong shape."""
    for name, (a, shape) in arrays.items():
        if a.shape != shape:
            raise ValueError(f"{model} filter: {name} has shape {a.shape}, expected {shape}")


_EMPTY = np.zeros(0)
