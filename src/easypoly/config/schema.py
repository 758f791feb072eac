"""Typed tracker configuration (pydantic v2, frozen, unknown keys are errors).

Every default lives in the schema's modules; YAML presets only override. Per-class values are
:class:`PerClass` mappings keyed by class *name* (see :mod:`easypoly.classes`) plus an optional
``default`` entry used for classes not listed; in YAML a bare scalar means "this value for every
class"::

    lifecycle:
      max_age: 20                 # every class
      score_predict:
        decay: {default: 0.5, car: 0.26}

Each Easy-Poly module can be switched by one field: DTO by ``association.matcher`` ("dto" vs
the baseline "hungarian"), DMM by ``filter.dmm.enabled``; the life-cycle adjustment (LM) is
the preset layer ``easypoly_lm`` (see :mod:`easypoly.config.loader`).

By module: :mod:`.fields` (field types, :class:`PerClass`), :mod:`.stages` (the sections of the
per-frame stages), :mod:`.offline` (``offline``); this one holds the root :class:`TrackerConfig`.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from pydantic import BaseModel, field_validator, model_validator

from easypoly.classes import NUSCENES_TRACKING_CLASSES, register_classes
from easypoly.config.fields import (
    FloatPerClass,
    MatcherPerClass,
    MetricPerClass,
    MotionPerClass,
    NonNegFloatPerClass,
    NonNegIntPerClass,
    ParamsPerClass,
    PerClass,
    PositiveFloatPerClass,
    PositiveIntPerClass,
    ScoreUpdatePerClass,
    SizeModePerClass,
    _Section,
    for_class,
)
from easypoly.config.offline import (
    OfflineConfig,
    OfflineGapsConfig,
    OfflinePruneConfig,
    OfflineRescoreConfig,
    OfflineSmoothingConfig,
)
from easypoly.config.stages import (
    AssociationConfig,
    BicycleConfig,
    DeathConfig,
    DMMConfig,
    FilterConfig,
    LifecycleConfig,
    LowScoreConfig,
    MotionConfig,
    NMSConfig,
    PreprocessConfig,
    ScorePredictConfig,
    SizeFilterConfig,
    Stage1Config,
    Stage2Config,
)

__all__ = [
    "AssociationConfig",
    "BicycleConfig",
    "DMMConfig",
    "DeathConfig",
    "FilterConfig",
    "FloatPerClass",
    "LifecycleConfig",
    "LowScoreConfig",
    "MatcherPerClass",
    "MetricPerClass",
    "MotionConfig",
    "MotionPerClass",
    "NMSConfig",
    "NonNegFloatPerClass",
    "NonNegIntPerClass",
    "OfflineConfig",
    "OfflineGapsConfig",
    "OfflinePruneConfig",
    "OfflineRescoreConfig",
    "OfflineSmoothingConfig",
    "ParamsPerClass",
    "PerClass",
    "PositiveFloatPerClass",
    "PositiveIntPerClass",
    "PreprocessConfig",
    "ScorePredictConfig",
    "ScoreUpdatePerClass",
    "SizeFilterConfig",
    "SizeModePerClass",
    "Stage1Config",
    "Stage2Config",
    "TrackerConfig",
    "for_class",
]


class TrackerConfig(_Section):
    """Everything the tracker needs; build with :func:`easypoly.config.load_config`."""

    #: classes the tracker handles (others are dropped at input); a name the vocabulary does
    #: not know yet is registered (:func:`easypoly.classes.register_classes`), so that the
    #: per-class values below may be keyed by it
    classes: tuple[str, ...] = NUSCENES_TRACKING_CLASSES
    preprocess: PreprocessConfig = PreprocessConfig()
    motion: MotionConfig = MotionConfig()
    filter: FilterConfig = FilterConfig()
    association: AssociationConfig = AssociationConfig()
    lifecycle: LifecycleConfig = LifecycleConfig()
    offline: OfflineConfig = OfflineConfig()

    @field_validator("classes")
    @classmethod
    def _register_classes(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if not value:
            raise ValueError("at least one class is needed")
        if len(set(value)) != len(value):
            raise ValueError(f"classes are repeated: {list(value)}")
        register_classes(value)  # before the sections (validated after this field) use them
        return value

    @model_validator(mode="after")
    def _every_class_resolves(self) -> TrackerConfig:
        gaps = []
        for path, per_class in _per_class_fields(self):
            missing = [name for name in self.classes if not per_class.has(name)]
            if missing:
                gaps.append(f"{path} has no value for {', '.join(missing)} and no default")
        if gaps:  # all at once: a new class usually lacks several
            raise ValueError("; ".join(gaps))
        for name in self.classes:
            model, kwargs = self.motion.model_kwargs(name)
            _check_model_params(model, kwargs, name)
        return self

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML-ready dict (tuples as lists) that :func:`load_config` reads back."""
        return self.model_dump(mode="json")


def _per_class_fields(model: BaseModel, prefix: str = "") -> Iterator[tuple[str, PerClass]]:
    for field in type(model).model_fields:
        value = getattr(model, field)
        path = f"{prefix}{field}"
        if isinstance(value, PerClass):
            yield path, value
        elif isinstance(value, BaseModel):
            yield from _per_class_fields(value, path + ".")


def _check_model_params(model: str, kwargs: dict[str, Any], class_name: str) -> None:
    """Keyword arguments must be fields of the motion model's dataclass, with values it accepts
    (e.g. a ``q_fixed`` variance for every kind of the model's state)."""
    import dataclasses

    from easypoly.motion import MOTION_MODELS

    known = {f.name for f in dataclasses.fields(MOTION_MODELS[model])}
    unknown = sorted(set(kwargs) - known)
    if unknown:
        raise ValueError(
            f"motion.params for {class_name!r}: {model} has no parameter(s) {', '.join(unknown)} "
            f"(known: {', '.join(sorted(known))})"
        )
    try:
        MOTION_MODELS[model](**kwargs)
    except (TypeError, ValueError) as error:
        raise ValueError(f"motion.params for {class_name!r}: {error}") from None
