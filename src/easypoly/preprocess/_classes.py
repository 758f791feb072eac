"""Per-class settings (keyed by class name) as arrays indexed by class id."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from easypoly.classes import CLASS_ID
from easypoly.errors import InputError


def check_class_names(values: Mapping[str, object], field: str) -> None:
    """Raise :class:`InputError` if ``values`` has a key that is not a known class name."""
    unknown = [name for name in values if name not in CLASS_ID]
    if unknown:
        raise InputError(
            f"{field}: unknown class name(s) {', '.join(map(repr, unknown))}; "
            f"known classes: {', '.join(CLASS_ID)}"
        )


def per_class_array(values: Mapping[str, float] | float, default: float, field: str) -> np.ndarray:
    """(n_classes,) float array: ``values[name]`` (or the scalar ``values``), else ``default``."""
    if not isinstance(values, Mapping):
        return np.full(len(CLASS_ID), float(values))
    check_class_names(values, field)
    out = np.full(len(CLASS_ID), float(default))
    for name, value in values.items():
        out[CLASS_ID[name]] = float(value)
    return out
