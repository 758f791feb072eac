"""Field types of the config schema: registered names, checked numbers, per-class values."""

from __future__ import annotations

import math
from typing import Annotated, Any, Generic, Literal, TypeVar

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    RootModel,
    Tag,
    field_validator,
    model_validator,
)

from easypoly.classes import CLASS_ID

T = TypeVar("T")


def _registered(kind: str, registry_of):
    """An AfterValidator accepting only names registered in ``registry_of()`` (read lazily, so
    metrics or matchers registered later are accepted too); a name not registered first loads
    the installed plugins (:func:`easypoly.plugins.load_plugins`)."""

    def check(name: str) -> str:
        known = registry_of()
        if name not in known:
            from easypoly.plugins import load_plugins

            load_plugins()
            known = registry_of()
        if name not in known:
            raise ValueError(f"unknown {kind} {name!r} (known: {', '.join(sorted(known))})")
        return name

    return AfterValidator(check)


def _metrics():
    from easypoly.geometry import METRICS

    return METRICS


def _matchers():
    from easypoly.association import MATCHERS

    return MATCHERS


def _motion_models():
    from easypoly.motion import MOTION_MODELS

    return MOTION_MODELS


def _size_modes():
    from easypoly.filters import SIZE_MODES

    return SIZE_MODES


#: a similarity metric registered in easypoly.geometry.METRICS
Metric = Annotated[str, _registered("similarity metric", _metrics)]
#: a matcher registered in easypoly.association.MATCHERS
MatcherName = Annotated[str, _registered("matcher", _matchers)]
#: a motion model registered in easypoly.motion.MOTION_MODELS
MotionName = Annotated[str, _registered("motion model", _motion_models)]
#: a mode of easypoly.filters.SizeFilter
SizeMode = Annotated[str, _registered("size filter mode", _size_modes)]

DEFAULT_KEY = "default"


def _number_like(value: Any) -> Any:
    """Reject what a number field would otherwise take silently: a boolean (YAML's ``true``
    would be 1: ``max_age: true``) and NaN (compares false with everything: a score threshold
    of NaN drops every box)."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got the boolean {value}")
    if isinstance(value, float) and value != value:
        raise ValueError("expected a number, got NaN")
    if isinstance(value, str) and value.strip().lower().lstrip("+-") in ("nan", ".nan"):
        raise ValueError(f"expected a number, got {value!r}")
    return value


_NUMBER = BeforeValidator(_number_like)
#: a threshold: any real number, -inf / inf included ("no limit": ``score_threshold: -.inf``)
Threshold = Annotated[float, _NUMBER]
#: every other number is finite
Finite = Annotated[float, _NUMBER, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, _NUMBER, Field(gt=0.0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, _NUMBER, Field(ge=0.0, allow_inf_nan=False)]
UnitFloat = Annotated[float, _NUMBER, Field(ge=0.0, le=1.0)]
PositiveInt = Annotated[int, _NUMBER, Field(ge=1)]
NonNegInt = Annotated[int, _NUMBER, Field(ge=0)]
ScoreUpdate = Literal["detection", "multiply", "parallel"]


class _Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)


class PerClass(RootModel[dict[str, T]], Generic[T]):
    """A value per class name, with an optional ``default`` for the classes not listed.

    Validation accepts a mapping ``{class name or "default": value}`` or a bare value (meaning
    ``{"default": value}``). Keys must be known class names (:data:`easypoly.classes.CLASS_ID`;
    a :class:`~easypoly.config.schema.TrackerConfig` registers its ``classes`` first).
    """

    model_config = ConfigDict(frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _scalar_means_default(cls, value: Any) -> Any:
        if isinstance(value, PerClass):
            return value.root
        return value if isinstance(value, dict) else {DEFAULT_KEY: value}

    @field_validator("root")
    @classmethod
    def _known_keys(cls, value: dict[str, T]) -> dict[str, T]:
        for key in value:
            if key != DEFAULT_KEY and key not in CLASS_ID:
                raise ValueError(
                    f"unknown class {key!r} (known: {', '.join(CLASS_ID)}, or 'default'; "
                    "a new class must be listed in the config's classes)"
                )
        return value

    def has(self, name: str) -> bool:
        """True when ``name`` has a value (its own or the default)."""
        return name in self.root or DEFAULT_KEY in self.root

    def get(self, name: str) -> T:
        """The value for class ``name`` (its own entry, else the default)."""
        if name in self.root:
            return self.root[name]
        if DEFAULT_KEY in self.root:
            return self.root[DEFAULT_KEY]
        raise KeyError(f"no value for class {name!r} and no default")

    def resolve(self, classes: tuple[str, ...] | list[str]) -> dict[str, T]:
        """``{class name: value}`` for every class of ``classes``."""
        return {name: self.get(name) for name in classes}


# Concrete per-class types: module-level classes so that configs pickle (process executors).


class FloatPerClass(PerClass[Threshold]):
    """Per-class threshold: a real number, -inf / inf included (not NaN)."""


class PositiveFloatPerClass(PerClass[PositiveFloat]):
    """Per-class number > 0."""


class NonNegFloatPerClass(PerClass[NonNegFloat]):
    """Per-class number >= 0."""


class PositiveIntPerClass(PerClass[PositiveInt]):
    """Per-class integer >= 1."""


class NonNegIntPerClass(PerClass[NonNegInt]):
    """Per-class integer >= 0."""


class MatcherPerClass(PerClass[MatcherName]):
    """Per-class matcher name."""


class ScoreUpdatePerClass(PerClass[ScoreUpdate]):
    """Per-class score update mode."""


def for_class(value: T | PerClass[T], name: str) -> T:
    """The value of a field that is either one value for every class or a :class:`PerClass`."""
    return value.get(name) if isinstance(value, PerClass) else value


def _which(value: Any) -> str:
    return "@per_class" if isinstance(value, dict | PerClass) else "@all"


def _one_or_per_class(one: Any, per_class: type) -> Any:
    """Field type: a bare value (kept as it is: the value of every class) or a per-class mapping.
    The union's tags start with "@" (the loader leaves them out of error locations)."""
    return Annotated[
        Annotated[one, Tag("@all")] | Annotated[per_class, Tag("@per_class")], Discriminator(_which)
    ]


MatcherOrPerClass = _one_or_per_class(MatcherName, MatcherPerClass)
PositiveIntOrPerClass = _one_or_per_class(PositiveInt, PositiveIntPerClass)
NonNegIntOrPerClass = _one_or_per_class(NonNegInt, NonNegIntPerClass)
NonNegFloatOrPerClass = _one_or_per_class(NonNegFloat, NonNegFloatPerClass)
ScoreUpdateOrPerClass = _one_or_per_class(ScoreUpdate, ScoreUpdatePerClass)


class MetricPerClass(PerClass[Metric]):
    """Per-class similarity metric name."""


class MotionPerClass(PerClass[MotionName]):
    """Per-class motion model name."""


class SizeModePerClass(PerClass[SizeMode]):
    """Per-class size filter mode."""


def _finite_number(value: Any, key: str = "") -> float:
    """A finite number (not a boolean); a numeric string counts, as for every number field
    (PyYAML reads ``1.0e6``, without a sign in the exponent, as a string)."""
    where = f"{key}: " if key else ""
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise ValueError(f"{where}expected a number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    except ValueError:
        raise ValueError(f"{where}expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{where}expected a finite number, got {value!r}")
    return number


def _param_value(value: Any) -> float | dict[str, float] | None:
    """A motion-model parameter: a finite number, a ``{kind: number}`` map or null."""
    if value is None:
        return None
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        return _finite_number(value)
    if isinstance(value, dict):
        if not all(isinstance(key, str) for key in value):
            raise ValueError(f"map keys must be names, got {list(value)!r}")
        return {key: _finite_number(v, key) for key, v in value.items()}
    raise ValueError(f"expected a number, a {{kind: number}} map or null, got {value!r}")


ParamValue = Annotated[Any, AfterValidator(_param_value)]


class ParamsPerClass(PerClass[dict[str, ParamValue]]):
    """Per-class keyword arguments (numbers, ``{kind: variance}`` maps such as ``q_fixed``, or
    null)."""
