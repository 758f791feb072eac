"""Batched motion models (physics only): CV, CA, CVBox (linear), CTRA, Bicycle (extended).

Each model is a frozen dataclass of its noise and geometry parameters with the methods
``f``, ``F``, ``f_and_F``, ``h``, ``H``, ``h_and_H``, ``Q``, ``R``, ``measurement``,
``init_state``, ``center``, ``yaw``, ``velocity`` (real vx, vy in m/s) and ``speed``; see
:mod:`easypoly.motion.base` for the shared conventions. ``make_model(name, **params)``
builds one by registered name; :func:`register_motion_model` adds a user's model (see
``docs/extending.md``). A model class's :class:`Kernels` (numba scalar kernels, compiled
with :func:`njit`) put its tracks on the filters' numba path.
"""

from __future__ import annotations

from easypoly._numba import njit
from easypoly.errors import InputError
from easypoly.motion.base import Kernels, MotionModel, arc_integrals
from easypoly.motion.bicycle import Bicycle
from easypoly.motion.linear import CA, CV, CVBox
from easypoly.motion.nonlinear import CTRA

__all__ = [
    "CA",
    "CTRA",
    "CV",
    "CVBox",
    "MOTION_MODELS",
    "Bicycle",
    "Kernels",
    "MotionModel",
    "arc_integrals",
    "make_model",
    "njit",
    "register_motion_model",
]

MOTION_MODELS: dict[str, type[MotionModel]] = {
    "cv": CV,
    "cv_box": CVBox,
    "ca": CA,
    "ctra": CTRA,
    "bicycle": Bicycle,
}


def register_motion_model(name: str, cls: type[MotionModel]) -> type[MotionModel]:
    """Add the :class:`MotionModel` subclass ``cls`` to :data:`MOTION_MODELS` under ``name``
    (lower case; a name can be registered once); the config then accepts it as
    ``motion.model``. A user model runs on the filters' numba path when its class sets
    :class:`Kernels`, else on numpy. Returns ``cls``."""
    if not (isinstance(cls, type) and issubclass(cls, MotionModel)):
        raise TypeError(f"motion model {name!r} must be a MotionModel subclass, got {cls!r}")
    if name != name.lower():
        raise ValueError(f"motion model names are lower case, got {name!r}")
    if name in MOTION_MODELS:
        raise ValueError(f"motion model {name!r} is already registered")
    MOTION_MODELS[name] = cls
    return cls


def make_model(name: str, **params) -> MotionModel:
    """The motion model registered as ``name`` ("cv", "ca", "cv_box", "ctra", "bicycle") with
    ``params``."""
    try:
        cls = MOTION_MODELS[name.lower()]
    except KeyError:
        raise InputError(
            f"unknown motion model {name!r}; choose one of {sorted(MOTION_MODELS)}"
        ) from None
    return cls(**params)
