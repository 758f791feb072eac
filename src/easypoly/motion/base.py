"""Shared machinery of the motion models: the base class and the arc integrals of turning motion.

Every model is batched over N tracks. Conventions shared by all models:

* ``x`` (N, S) states, ``P`` (N, S, S) covariances, ``dt`` a scalar or (N,) seconds.
* The measurement is ``[x, y, vx, vy, yaw]`` (M = 5, metres, m/s, rad) when ``measure_velocity``
  is true (nuScenes detectors estimate a velocity), else ``[x, y, yaw]`` (M = 3, e.g. KITTI).
  The time-invariant states z, w, l, h are not part of the motion state: they are kept by
  :mod:`easypoly.filters.size` (except in models with ``filters_box``, e.g. CVBox, which
  filter them and measure ``[x, y, (vx, vy,) z, w, l, h, yaw]``).
* ``length`` (N,) box length in metres: only the Bicycle model uses it (its wheelbase is a
  fraction of the box length); every model accepts it so callers need not special-case.
* Yaw is wrapped to [-pi, pi) by ``f``; Jacobians are those of the unwrapped map.
* Noise: by default Q follows from each model's white-noise inputs over dt, R and the new-track
  P from the ``*_std`` fields. ``q_fixed`` / ``r_fixed`` / ``p0_fixed`` replace them by fixed
  diagonal matrices, Q per step whatever dt is: the form of Fast-Poly's released code. They
  give one variance per *kind* of state (:data:`STATE_KINDS`: position, velocity or speed,
  acceleration, heading, turn = yaw rate or slip), and each model places them on its own
  state (``state_kinds``), so a class keeps its noise when its motion model changes.
* Fast path: a model class may carry numba scalar kernels (:class:`Kernels`, one track per
  call) that the generic kernels of :mod:`easypoly.filters._kernels` run; the batched numpy
  methods stay the reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from easypoly._numba import njit
from easypoly.boxes import wrap_angle

__all__ = [
    "STATE_KINDS",
    "Kernels",
    "MotionModel",
    "arc_integrals",
    "as_dt",
    "scalar_arc_integrals",
    "white_input_noise",
]

#: Kinds of state component that fixed noise is given for: position (m), velocity or speed
#: (m/s), acceleration (m/s^2), heading (rad), turn (yaw rate rad/s, or slip angle rad), size
#: (box w, l, h in m; only models that filter the box size hold it).
STATE_KINDS: tuple[str, ...] = ("pos", "vel", "acc", "yaw", "turn", "size")

# Series of G_n(u) = int_0^1 t^n e^{iut} dt = sum_k (iu)^k / (k! (k + n + 1)), n = 0, 1, 2.
_SERIES_TERMS = 14
_SERIES_POWERS = np.arange(_SERIES_TERMS)
_SERIES_COEF = np.array(
    [[1j**k / (math.factorial(k) * (k + n + 1)) for n in range(3)] for k in range(_SERIES_TERMS)]
)
# Below this |u| the closed forms lose digits to cancellation; the series is exact to ~1e-15.
_SERIES_BELOW = 0.5


def as_dt(dt: float | np.ndarray, n: int) -> np.ndarray:
    """``dt`` (scalar or (N,), seconds; also used for lengths) as a C-contiguous float (N,)."""
    a = np.asarray(dt, dtype=np.float64)
    if a.ndim == 0:
        out = np.empty(n)
        out.fill(a)
        return out
    if a.shape != (n,):
        raise ValueError(f"expected a scalar or shape ({n},), got shape {a.shape}")
    return np.ascontiguousarray(a)


def white_input_noise(G: np.ndarray, var: np.ndarray) -> np.ndarray:
    """(N, S, S) process noise ``G diag(var) G^T`` of white inputs with gains G (N, S, I) and
    variances var (I,)."""
    return (G * var) @ G.swapaxes(-1, -2)


def arc_integrals(u: np.ndarray) -> np.ndarray:
    """(N, 3) complex ``G_n(u) = int_0^1 t^n exp(i u t) dt`` for n = 0, 1, 2.

    They give turning motion in closed form: a body with heading ``th + w t`` and speed
    ``v + a t`` moves by ``exp(i th) (v T G_0(wT) + a T^2 G_1(wT))`` in time T (x + i y), and
    ``dG_n/du = i G_{n+1}``. Evaluated by a power series for small |u| (no 1/u blow-up as the
    turn rate goes to 0) and by the recursion ``G_n = (exp(iu) - n G_{n-1}) / (iu)`` otherwise.
    """
    u = np.asarray(u, dtype=np.float64)
    small = np.abs(u) < _SERIES_BELOW
    series = np.power.outer(np.where(small, u, 0.0), _SERIES_POWERS) @ _SERIES_COEF
    iu = 1j * np.where(small, 1.0, u)
    e = np.exp(iu)
    g0 = (e - 1.0) / iu
    g1 = (e - g0) / iu
    g2 = (e - 2.0 * g1) / iu
    return np.where(small[:, None], series, np.stack([g0, g1, g2], axis=-1))


@njit(inline="always")
def scalar_arc_integrals(u):
    """``(G_0, G_1, G_2)`` (complex) of :func:`arc_integrals` at one real ``u``: the kernels'
    version."""
    if abs(u) < _SERIES_BELOW:
        g0 = 0j
        g1 = 0j
        g2 = 0j
        term = 1.0 + 0j
        for m in range(_SERIES_TERMS):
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
    return g0, g1, g2


class Kernels(NamedTuple):
    """A motion model's scalar kernels: functions compiled with ``njit`` (easypoly's lazy one,
    :func:`easypoly.motion.njit`, or numba's; ``inline="always"`` spares a call per track)
    that the filters' generic predict and update kernels call for one track at a time.
    ``x`` (N, S) is the filter group's state and ``i`` the track's row, ``params`` the
    model's :meth:`~MotionModel.kernel_params`, ``length`` the track's box length in metres
    (NaN unless :meth:`~MotionModel.needs_length`).

    * ``speed(x, i) -> float``: ground speed (m/s), as :meth:`~MotionModel.speed`.
    * ``transition(x, i, T, length, params, xo, F, G)``: a step of ``T`` seconds; writes
      ``f(x)`` into row ``i`` of ``xo`` (N, S), which arrives as a copy of ``x`` (the heading
      need not be wrapped: the filter wraps it), the Jacobian into ``F`` (S, S), which
      arrives as the identity, and the noise gain into ``G`` (S, I), which arrives as zeros
      (I = ``input_variances().size``; Q = G diag(input_variances) G^T).
    * ``measurement(x, i, length, params, hx, H)``: writes ``h(x)`` into ``hx`` (M,) and its
      Jacobian into ``H`` (M, S), which arrives as zeros.
    """

    speed: Callable
    transition: Callable
    measurement: Callable


@dataclass(frozen=True)
class MotionModel:
    """Base of the batched motion models (physics only; the filters live in easypoly.filters).

    Fields shared by every model: ``measure_velocity`` (see the module docstring); ``pos_std``
    (m), ``vel_std`` (m/s), ``yaw_std`` (rad) give the default R and the new-track P;
    ``init_vel_std_unknown`` (m/s) is the new-track speed std when the velocity is unknown.
    ``q_fixed``, ``r_fixed``, ``p0_fixed``: ``{kind: variance}`` over :data:`STATE_KINDS`;
    when given, fixed diagonal Q (per step), R and new-track P instead (see the module
    docstring); every kind the state (or, for R, the measurement) holds needs a value.
    Subclasses are frozen dataclasses adding their noise parameters; they define the class
    attributes ``name``, ``state_names``, ``linear`` and ``yaw_index``, and the methods
    ``f_and_F``, ``h_and_H``, ``_kinematic_Q``, ``input_variances``, ``velocity`` and
    ``_box_state`` / ``_init_std``. A class that sets ``kernels`` (:class:`Kernels`) in its own
    body runs on the filters' numba fast path; the others, subclasses of a model with kernels
    included (they may change its formulas), run on numpy.
    """

    name: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    #: the :data:`STATE_KINDS` entry of each state component
    state_kinds: ClassVar[tuple[str, ...]]
    linear: ClassVar[bool]
    yaw_index: ClassVar[int]
    #: the model filters the box's z, w, l, h (``box_size``); else the size filter keeps them
    filters_box: ClassVar[bool] = False
    #: scalar kernels of the fast path (used only where the class itself sets them)
    kernels: ClassVar[Kernels | None] = None

    measure_velocity: bool = True
    pos_std: float = 0.5
    vel_std: float = 1.0
    yaw_std: float = 0.3
    init_vel_std_unknown: float = 10.0
    q_fixed: tuple[tuple[str, float], ...] | None = None
    r_fixed: tuple[tuple[str, float], ...] | None = None
    p0_fixed: tuple[tuple[str, float], ...] | None = None

    def __post_init__(self) -> None:
        for name, needed, positive in (
            ("q_fixed", self.state_kinds, False),
            ("r_fixed", self.meas_kinds, True),
            ("p0_fixed", self.state_kinds, True),
        ):
            value = getattr(self, name)
            if value is None:
                continue
            value = dict(value)
            unknown = sorted(set(value) - set(STATE_KINDS))
            missing = sorted(set(needed) - set(value))
            if unknown or missing:
                kinds = ", ".join(sorted(set(needed)))
                raise ValueError(
                    f"{self.name}: {name} needs a variance for each of {kinds}"
                    f" (kinds: {', '.join(STATE_KINDS)})"
                    + (f"; unknown {', '.join(unknown)}" if unknown else "")
                    + (f"; missing {', '.join(missing)}" if missing else "")
                )
            value = {k: float(v) for k, v in value.items()}
            if not all(np.isfinite(v) and (v > 0 if positive else v >= 0) for v in value.values()):
                raise ValueError(f"{self.name}: {name} must be finite and positive, got {value}")
            # a config's mapping becomes a hashable, ordered tuple of pairs
            object.__setattr__(self, name, tuple(sorted(value.items())))

    def fixed_variances(self, name: str) -> np.ndarray | None:
        """The diagonal of the fixed ``"q"``, ``"r"`` or ``"p0"`` matrix ((S,) or (M,)), or None
        when that noise is not fixed."""
        value = getattr(self, f"{name}_fixed")
        if value is None:
            return None
        kinds = dict(value)
        return np.array([kinds[k] for k in (self.meas_kinds if name == "r" else self.state_kinds)])

    def kernel_params(self) -> np.ndarray:
        """(P,) float parameters that the :attr:`kernels` read (none by default)."""
        return np.zeros(0)

    def needs_length(self, step: str) -> bool:
        """Whether the ``"predict"`` (f) or ``"update"`` (h) step reads the box length."""
        return False

    # ------------------------------------------------------------------ dimensions
    @property
    def state_dim(self) -> int:
        """S, the number of state components."""
        return len(self.state_names)

    @property
    def meas_names(self) -> tuple[str, ...]:
        """Names of the measurement components."""
        return ("x", "y", "vx", "vy", "yaw") if self.measure_velocity else ("x", "y", "yaw")

    @property
    def meas_kinds(self) -> tuple[str, ...]:
        """The :data:`STATE_KINDS` entry of each measurement component."""
        return (
            ("pos", "pos", "vel", "vel", "yaw") if self.measure_velocity else ("pos", "pos", "yaw")
        )

    @property
    def meas_dim(self) -> int:
        """M, the number of measurement components."""
        return 5 if self.measure_velocity else 3

    @property
    def yaw_meas_index(self) -> int:
        """Index of the heading in the measurement vector."""
        return self.meas_dim - 1

    @property
    def R(self) -> np.ndarray:
        """(M, M) default measurement noise: ``diag(r_diag)``, else the diagonal of pos_std^2,
        vel_std^2, yaw_std^2."""
        fixed = self.fixed_variances("r")
        if fixed is not None:
            return np.diag(fixed)
        p, v, y = self.pos_std**2, self.vel_std**2, self.yaw_std**2
        return np.diag([p, p, v, v, y] if self.measure_velocity else [p, p, y])

    # ------------------------------------------------------------------ dynamics
    def f(self, x: np.ndarray, dt: float | np.ndarray, length: np.ndarray | None = None):
        """(N, S) states propagated by ``dt`` seconds (yaw wrapped)."""
        return self.f_and_F(x, dt, length)[0]

    def F(self, x: np.ndarray, dt: float | np.ndarray, length: np.ndarray | None = None):
        """(N, S, S) Jacobian of ``f`` with respect to the state."""
        return self.f_and_F(x, dt, length)[1]

    def f_and_F(self, x, dt, length=None) -> tuple[np.ndarray, np.ndarray]:
        """``(f(x, dt), F(x, dt))`` computed together (what the filters call)."""
        raise NotImplementedError

    def Q(self, x, dt, length=None) -> np.ndarray:
        """(N, S, S) process noise covariance of a step of ``dt``: the fixed ``q_fixed``
        diagonal, else the model's white inputs accumulated over ``dt``."""
        fixed = self.fixed_variances("q")
        if fixed is not None:
            return np.broadcast_to(np.diag(fixed), (np.shape(x)[0],) + (self.state_dim,) * 2)
        return self._kinematic_Q(x, dt, length)

    def _kinematic_Q(self, x, dt, length=None) -> np.ndarray:
        """(N, S, S) process noise of the white noise inputs over ``dt``."""
        raise NotImplementedError

    def input_variances(self) -> np.ndarray:
        """(I,) variances of the model's white noise inputs, in the order of the columns of
        its noise gain (see the subclass docstring)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ measurement
    def h(self, x: np.ndarray, length: np.ndarray | None = None) -> np.ndarray:
        """(N, M) predicted measurement (``length`` (N,) box lengths, for the Bicycle)."""
        return self.h_and_H(x, length)[0]

    def H(self, x: np.ndarray, length: np.ndarray | None = None) -> np.ndarray:
        """Measurement Jacobian: (M, S) for linear models, (N, M, S) otherwise."""
        return self.h_and_H(x, length)[1]

    def h_and_H(self, x, length=None) -> tuple[np.ndarray, np.ndarray]:
        """``(h(x), H(x))`` computed together."""
        raise NotImplementedError

    def measurement(self, box7: np.ndarray, velocity: np.ndarray | None = None) -> np.ndarray:
        """(N, M) measurement vectors from (N, 7) boxes ``[x, y, z, w, l, h, yaw]`` and (N, 2)
        detector velocities (required when ``measure_velocity``)."""
        box7 = np.asarray(box7, dtype=np.float64)
        if not self.measure_velocity:
            return box7[:, [0, 1, 6]]
        if velocity is None:
            raise ValueError(f"{self.name}: measure_velocity is set but no velocity was given")
        return np.concatenate([box7[:, :2], velocity, box7[:, 6:7]], axis=1)

    # ------------------------------------------------------------------ state access
    def init_state(
        self, box7: np.ndarray, velocity: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """New tracks from (N, 7) boxes and (N, 2) velocities (m/s; None = unknown, taken as 0
        with std ``init_vel_std_unknown``; ignored when the model does not measure velocity).
        Returns x (N, S) and a diagonal P (N, S, S)."""
        box7 = np.asarray(box7, dtype=np.float64).reshape(-1, 7)
        known = velocity is not None and self.measure_velocity
        vel = (
            np.asarray(velocity, dtype=np.float64).reshape(-1, 2)
            if known
            else np.zeros((box7.shape[0], 2))
        )
        x = self._box_state(box7, vel)
        S = self.state_dim
        var = self.fixed_variances("p0")
        if var is None:
            var = self._init_std(self.vel_std if known else self.init_vel_std_unknown) ** 2
        P = np.zeros((box7.shape[0], S, S))
        P.reshape(-1, S * S)[:, :: S + 1] = var  # the diagonals
        return x, P

    def box_size(self, x: np.ndarray) -> np.ndarray:
        """(N, 4) the box's z, w, l, h from states (models with ``filters_box`` only)."""
        raise NotImplementedError(f"{self.name} does not filter the box size")

    def center(self, x: np.ndarray, length: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) BEV box centre x, y in metres (``length`` (N,): box lengths, for models whose
        reference point is not the box centre)."""
        return x[:, :2]

    def yaw(self, x: np.ndarray) -> np.ndarray:
        """(N,) heading in radians, wrapped to [-pi, pi)."""
        return wrap_angle(x[:, self.yaw_index])

    def velocity(self, x: np.ndarray) -> np.ndarray:
        """(N, 2) ground velocity (vx, vy) in m/s (never speed/acceleration)."""
        raise NotImplementedError

    def speed(self, x: np.ndarray) -> np.ndarray:
        """(N,) ground speed in m/s."""
        return np.hypot(*self.velocity(x).T)

    def _box_state(self, box7: np.ndarray, vel: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _init_std(self, vel_std: float) -> np.ndarray:
        """(S,) new-track state stds, given the std (m/s) of the initial velocity."""
        raise NotImplementedError
