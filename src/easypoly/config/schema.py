"""Typed tracker configuration (pydantic v2, frozen, unknown keys are errors).

Every default lives here; YAML presets only override. Per-class values are :class:`PerClass`
mappings keyed by class *name* (see :mod:`easypoly.classes`) plus an optional ``default`` entry
used for classes not listed; in YAML a bare scalar means "this value for every class"::

    lifecycle:
      max_age: 20                 # every class
      score_predict:
        decay: {default: 0.5, car: 0.26}

Each Easy-Poly module can be switched by one field: DTO by ``association.matcher`` ("dto" vs
the baseline "hungarian"), DMM by ``filter.dmm.enabled``; the life-cycle adjustment (LM) is
the preset layer ``easypoly_lm`` (see :mod:`easypoly.config.loader`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING, Annotated, Any, Generic, Literal, TypeVar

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

from easypoly.classes import CLASS_NAMES, NUSCENES_TRACKING_CLASSES

if TYPE_CHECKING:
    from easypoly.filters import SizeFilter, TrackFilter
    from easypoly.lifecycle import LifecycleParams
    from easypoly.motion import MotionModel
    from easypoly.offline import OfflineParams
    from easypoly.preprocess import NMS, CircleNMS, ScoreFilter, SoftNMS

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
    ``{"default": value}``). Keys must be known class names (:data:`easypoly.classes.CLASS_NAMES`).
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
            if key != DEFAULT_KEY and key not in CLASS_NAMES:
                raise ValueError(
                    f"unknown class {key!r} (known: {', '.join(CLASS_NAMES)}, or 'default')"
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


# ----------------------------------------------------------------------------- pre-processing


#: NMS kinds of the pre-processing (``preprocess.nms.kind``)
NMSKind = Literal["greedy", "scale", "circle", "soft", "hierarchical"]
#: CenterPoint's nuScenes Circle NMS radii (m): the square roots of its ``min_radius`` (which it
#: compares with squared distances): car 4, truck 12, bus / trailer 10, motorcycle / bicycle
#: 0.85, pedestrian 0.175; cyclist as bicycle
CENTERPOINT_CIRCLE_RADIUS = {
    "bicycle": 0.922,
    "bus": 3.162,
    "car": 2.0,
    "motorcycle": 0.922,
    "pedestrian": 0.418,
    "trailer": 3.162,
    "truck": 3.464,
    "cyclist": 0.922,
}


class NMSConfig(_Section):
    """NMS per class (easypoly.preprocess), of one ``kind``:

    - ``greedy`` (default): greedy NMS by ``metric`` / ``threshold`` on the boxes enlarged by
      ``scale`` (Scale-NMS where a factor is not 1), pairs gated by ``gate_distance``;
    - ``scale``: the same, named as Scale-NMS: needs a ``scale`` factor other than 1;
    - ``circle``: CenterPoint's Circle NMS, centre distance <= ``circle_radius``;
    - ``soft``: Gaussian Soft-NMS, score x exp(-IoU^2 / ``soft_sigma``) by the rotated BEV IoU
      of the boxes enlarged by ``scale``, dropping the boxes below ``soft_threshold``;
    - ``hierarchical``: CNMSMM's: ``soft_threshold``, then circle, then soft.

    The soft kinds change scores (``select`` returns them). Fields a kind does not name are
    not used by it; circle and soft pairs are gated exactly (by the radius, by the boxes'
    circumscribed circles), not by ``gate_distance``.
    """

    enabled: bool = True
    kind: NMSKind = "greedy"
    metric: MetricPerClass = "iou_bev"
    #: a kept box suppresses a lower-scored one whose overlap is > this (distance metrics: whose
    #: distance in m is < this)
    threshold: FloatPerClass = 0.08
    #: Scale-NMS: boxes are enlarged by this factor before NMS (1.0 = plain NMS)
    scale: PositiveFloatPerClass = 1.0
    #: pairs with BEV centres farther apart than this (m) are never compared
    gate_distance: PositiveFloat = 5.0
    #: circle kinds: a kept box suppresses lower-scored ones of its class whose BEV centre is at
    #: most this far (m; negative: no Circle NMS for the class)
    circle_radius: FloatPerClass = CENTERPOINT_CIRCLE_RADIUS
    #: soft kinds: Gaussian decay width, score x exp(-IoU^2 / sigma) (Bodla et al.: 0.5)
    soft_sigma: PositiveFloatPerClass = 0.5
    #: soft kinds: boxes whose (decayed) score is below this are dropped
    soft_threshold: FloatPerClass = 0.1

    @model_validator(mode="after")
    def _scale_kind_scales(self) -> NMSConfig:
        if self.kind == "scale" and all(v == 1.0 for v in self.scale.root.values()):
            raise ValueError("kind 'scale' (Scale-NMS) needs a scale factor other than 1.0")
        return self


class PreprocessConfig(_Section):
    """Score filter (SF) and NMS."""

    #: detections scoring below this are dropped; any real number (raw logits allowed)
    score_threshold: FloatPerClass = 0.0
    #: a detection scoring exactly its threshold is kept (Fast-Poly drops it: false)
    keep_at_threshold: bool = True
    #: transform applied to detection scores before everything else ("sigmoid" for logits)
    score_transform: Literal["none", "sigmoid"] = "none"
    nms: NMSConfig = NMSConfig()

    def score_filter(self, classes: tuple[str, ...]) -> ScoreFilter:
        """The :class:`easypoly.preprocess.ScoreFilter` for ``classes``."""
        from easypoly.preprocess import ScoreFilter

        return ScoreFilter(self.score_threshold.resolve(classes), inclusive=self.keep_at_threshold)

    def nms_filter(self, classes: tuple[str, ...]) -> NMS | CircleNMS | SoftNMS | None:
        """The NMS of ``nms.kind`` for ``classes`` (None when disabled): an
        :class:`easypoly.preprocess.NMS` (greedy, scale), :class:`~easypoly.preprocess.CircleNMS`
        or :class:`~easypoly.preprocess.SoftNMS` (soft, hierarchical)."""
        from easypoly.preprocess import NMS, CircleNMS, SoftNMS

        n = self.nms
        if not n.enabled:
            return None
        if n.kind == "circle":
            return CircleNMS(n.circle_radius.resolve(classes))
        if n.kind in ("soft", "hierarchical"):
            return SoftNMS(
                sigma=n.soft_sigma.resolve(classes),
                threshold=n.soft_threshold.resolve(classes),
                scale=n.scale.resolve(classes),
                radius=n.circle_radius.resolve(classes) if n.kind == "hierarchical" else None,
            )
        return NMS(
            metric=n.metric.resolve(classes),
            threshold=n.threshold.resolve(classes),
            scale=n.scale.resolve(classes),
            max_dist=n.gate_distance,
        )


# ----------------------------------------------------------------------------- motion


class BicycleConfig(_Section):
    """Bicycle model geometry (:class:`easypoly.motion.Bicycle`): wheelbase = wheelbase_ratio x
    box length; the CoG lies rear_ratio x wheelbase behind the front axle, (0.5 - rear_ratio) x
    wheelbase ahead of the box centre (paper 0.6 / 0.3, Fast-Poly 0.8 / 0.5); the slip angle
    is clipped to +-max_slip rad (None: never, as in Fast-Poly)."""

    wheelbase_ratio: PositiveFloat = 0.6
    rear_ratio: Annotated[float, _NUMBER, Field(ge=0.0, lt=1.0)] = 0.3
    max_slip: PositiveFloat | None = 0.5


class MotionConfig(_Section):
    """Motion model per class (easypoly.motion.make_model)."""

    model: MotionPerClass = "ctra"
    #: the measurement includes the detector's velocity (nuScenes) or not (KITTI)
    measure_velocity: bool = True
    #: tracks missed in the last frame coast at constant velocity: their acceleration and turn
    #: states (yaw rate, slip) are set to 0 before they are predicted
    coast: bool = False
    bicycle: BicycleConfig = BicycleConfig()
    #: extra keyword arguments of the model (noise standard deviations, ...); a class's entry
    #: is merged over the ``default`` entry
    params: ParamsPerClass = {DEFAULT_KEY: {}}

    def build(self, name: str) -> MotionModel:
        """The motion model of class ``name`` (:func:`easypoly.motion.make_model`)."""
        from easypoly.motion import make_model

        model, kwargs = self.model_kwargs(name)
        return make_model(model, **kwargs)

    def model_kwargs(self, name: str) -> tuple[str, dict[str, Any]]:
        """``(model name, keyword arguments)`` for class ``name``, ready for ``make_model``."""
        model = self.model.get(name)
        kwargs: dict[str, Any] = {"measure_velocity": self.measure_velocity}
        if model == "bicycle":
            kwargs.update(self.bicycle.model_dump())
        kwargs.update(self.params.root.get(DEFAULT_KEY, {}))
        kwargs.update(self.params.root.get(name, {}))
        return model, kwargs


# ----------------------------------------------------------------------------- filters


class DMMConfig(_Section):
    """Easy-Poly's DMM (easypoly.filters.TrackFilter / AdaptiveNoise): confidence-weighted
    update and adaptive noise. R is scaled by ``r_decrease`` when the residual norm is below
    ``r_low`` and by ``r_increase`` above ``r_high``; Q likewise against the speed (m/s); the
    accumulated scales stay within [scale_min, scale_max] (None: unbounded)."""

    enabled: bool = False
    #: update weighted by the detection confidence w: x = x- + w K (z - H x-)
    confidence_weighting: bool = True
    #: w = weight_floor + (1 - weight_floor) * score (0: the paper's w = score)
    weight_floor: UnitFloat = 0.0
    #: adapt R from the residual norm and Q from the speed
    adaptive_noise: bool = True
    r_decrease: PositiveFloat = 0.9
    r_increase: PositiveFloat = 1.1
    r_low: NonNegFloat = 1.0
    r_high: NonNegFloat = 5.0
    q_decrease: PositiveFloat = 0.9
    q_increase: PositiveFloat = 1.1
    q_low: NonNegFloat = 1.0
    q_high: NonNegFloat = 10.0
    scale_min: PositiveFloat | None = 0.1
    scale_max: PositiveFloat | None = 10.0

    @model_validator(mode="after")
    def _ordered(self) -> DMMConfig:
        for lo, hi in (("r_low", "r_high"), ("q_low", "q_high"), ("scale_min", "scale_max")):
            a, b = getattr(self, lo), getattr(self, hi)
            if a is not None and b is not None and a > b:
                raise ValueError(f"{lo} ({a}) must not exceed {hi} ({b})")
        return self


class SizeFilterConfig(_Section):
    """Filter of the time-invariant states z, w, l, h."""

    mode: SizeModePerClass = "median"
    #: number of last matched detections the median / mean runs over
    window: PositiveIntPerClass = 3


class FilterConfig(_Section):
    """Kalman filter options."""

    dmm: DMMConfig = DMMConfig()
    size: SizeFilterConfig = SizeFilterConfig()
    #: correct measured headings that are off the track's by more than pi/2 by pi
    flip_heading: bool = True

    def track_filter(self, model: MotionModel) -> TrackFilter:
        """The :class:`easypoly.filters.TrackFilter` of a class group using ``model``; with DMM
        off: unweighted update and fixed noise."""
        from easypoly.filters import AdaptiveNoise, TrackFilter

        dmm = self.dmm
        adaptive = None
        if dmm.enabled and dmm.adaptive_noise:
            fields = dmm.model_dump(
                exclude={"enabled", "confidence_weighting", "adaptive_noise", "weight_floor"}
            )
            adaptive = AdaptiveNoise(**fields)
        return TrackFilter(
            model=model,
            confidence_weighting=dmm.enabled and dmm.confidence_weighting,
            adaptive=adaptive,
            weight_floor=dmm.weight_floor,
            flip_heading=self.flip_heading,
        )

    def size_filter(self, name: str) -> SizeFilter:
        """The :class:`easypoly.filters.SizeFilter` of class ``name``."""
        from easypoly.filters import SizeFilter

        return SizeFilter(window=self.size.window.get(name), mode=self.size.mode.get(name))


# ----------------------------------------------------------------------------- association


class Stage1Config(_Section):
    """First association stage."""

    metric: MetricPerClass = "a_giou_3d"
    #: largest cost (1 - similarity) a pair may have
    threshold: FloatPerClass = 1.0
    #: pairs with BEV centres farther apart than this (m) are never compared
    gate_distance: PositiveFloat = 3.0


class Stage2Config(_Section):
    """Second stage: re-associates what stage 1 left, with a looser metric and threshold."""

    enabled: bool = True
    metric: MetricPerClass = "a_giou_bev"
    threshold: FloatPerClass = 1.0
    #: matcher of stage 2; None = the same as stage 1
    matcher: MatcherName | None = None
    gate_distance: PositiveFloat = 3.0


class LowScoreConfig(_Section):
    """A last stage (BYTE-style, beyond the paper): the detections the score filter drops but
    that score at least ``min_score`` may continue the tracks left unmatched; they never start
    tracks. Off by default."""

    enabled: bool = False
    min_score: FloatPerClass = 0.0
    metric: MetricPerClass = "a_giou_bev"
    threshold: FloatPerClass = 1.0
    #: None = the matcher of stage 1
    matcher: MatcherName | None = None
    gate_distance: PositiveFloat = 3.0


class AssociationConfig(_Section):
    """Matching of detections to tracks, class by class."""

    #: "dto" (Easy-Poly), "hungarian" (baseline: threshold inside the solver), "greedy", "mnn";
    #: one for every class or per class (``{default: hungarian, pedestrian: greedy}``)
    matcher: MatcherOrPerClass = "hungarian"
    stage1: Stage1Config = Stage1Config()
    stage2: Stage2Config = Stage2Config()
    low_score: LowScoreConfig = LowScoreConfig()

    def kwargs(self, name: str) -> dict[str, Any]:
        """The association settings of class ``name`` (matcher, stage metrics and thresholds,
        gate), as keyword arguments."""
        s1, s2 = self.stage1, self.stage2
        return {
            "matcher": for_class(self.matcher, name),
            "metric": s1.metric.get(name),
            "threshold": s1.threshold.get(name),
            "gate_distance": s1.gate_distance,
            "stage2_metric": s2.metric.get(name) if s2.enabled else None,
            "stage2_threshold": s2.threshold.get(name),
            "stage2_gate_distance": s2.gate_distance,
            "stage2_matcher": s2.matcher,
        }


# ----------------------------------------------------------------------------- life-cycle


class ScorePredictConfig(_Section):
    """Track score while predicted: ``s * decay`` ("multiply") or ``max(s - decay, 0)``."""

    mode: Literal["multiply", "minus"] = "multiply"
    decay: NonNegFloatPerClass = 0.5


class DeathConfig(_Section):
    """Score-based death: a track dies when its average (or latest) score < threshold."""

    mode: Literal["average", "latest"] = "average"
    threshold: FloatPerClass = 0.04


class LifecycleConfig(_Section):
    """Births, scores, deaths and output (easypoly.lifecycle). ``min_hit``, ``score_update`` and
    ``punish_num`` take one value for every class or a per-class mapping."""

    #: matched frames a track needs to be confirmed (output); 1 = confirmed at birth
    min_hit: PositiveIntOrPerClass = 1
    #: in the first ``min_hit`` frames of a scene tracks are confirmed at birth
    warmup: bool = True
    #: an unconfirmed track dies at its first miss ("first_miss") or by max_age ("max_age",
    #: AB3DMOT: it stays matchable until then)
    tentative_death: Literal["first_miss", "max_age"] = "first_miss"
    #: a track dies after this many consecutive missed frames
    max_age: PositiveIntPerClass = 10
    score_predict: ScorePredictConfig = ScorePredictConfig()
    #: matched track score: "detection", "multiply" (pred x det), "parallel" 1-(1-det)(1-pred)
    score_update: ScoreUpdateOrPerClass = "parallel"
    death: DeathConfig = DeathConfig()
    #: unmatched confirmed tracks are output for at most this many predicted frames
    punish_num: NonNegIntOrPerClass = 1
    #: beyond the paper: the output score is the track score times 1 - exp(-hits / hits_tau),
    #: so that the few-hit tracks (most false positives) rank below long ones (0: off)
    hits_tau: NonNegFloat = 0.0
    #: beyond the paper: the output score is (1 - w) x the track score + w x its online average
    #: (the statistic of ``death.mode: average``), before the ``hits_tau`` factor (0: off)
    output_mean_weight: UnitFloat = 0.0

    def params(self, name: str) -> LifecycleParams:
        """The :class:`easypoly.lifecycle.LifecycleParams` of class ``name``."""
        from easypoly.lifecycle import LifecycleParams

        return LifecycleParams(
            min_hit=for_class(self.min_hit, name),
            max_age=self.max_age.get(name),
            decay=self.score_predict.decay.get(name),
            predict_mode=self.score_predict.mode,
            update_mode=for_class(self.score_update, name),
            death_mode=self.death.mode,
            death_threshold=self.death.threshold.get(name),
            punish_num=for_class(self.punish_num, name),
            warmup=self.warmup,
            tentative_death=self.tentative_death,
        )


# ----------------------------------------------------------------------------- offline


class OfflineSmoothingConfig(_Section):
    """RTS smoothing of each track (constant velocity on x, y, z and the unwrapped heading;
    w, l, h become the median over the track's matched boxes)."""

    enabled: bool = True
    #: sqrt of the white-acceleration spectral density on x, y (m s^-1.5: the velocity's
    #: standard deviation grows by this over 1 s)
    accel_noise: PositiveFloatPerClass = 2.0
    #: standard deviation (m) of the tracker's matched x, y taken as measurements
    position_std: PositiveFloatPerClass = 0.3
    #: the same for the heading (rad s^-1.5; rad)
    yaw_accel_noise: PositiveFloatPerClass = 0.5
    yaw_std: PositiveFloatPerClass = 0.15
    #: the same for z (m s^-1.5; m)
    z_accel_noise: PositiveFloat = 0.1
    z_std: PositiveFloat = 0.2


class OfflineGapsConfig(_Section):
    """Boxes for the frames a track is absent from between two of its boxes."""

    enabled: bool = True
    #: longest gap filled (frames). 8: chosen on the train conditions (benchmarks/robust_check.py,
    #: offline objective +9.40 at 3, +10.53 at 5, +11.42 at 8, +11.51 at 12)
    max_gap: PositiveInt = 8
    #: a filled box scores this x the lower score of the two boxes around its gap
    score_scale: UnitFloat = 0.5


class OfflinePruneConfig(_Section):
    """Removal of tracks with fewer than ``min_length`` matched boxes *and* a mean matched-box
    score below ``min_score``."""

    enabled: bool = True
    min_length: PositiveInt = 2
    min_score: Threshold = 0.1
    #: also drop each track's predicted boxes after its last matched box
    trim_tail: bool = True


class OfflineRescoreConfig(_Section):
    """One score for every box of a track: ``output`` (default), the mean score of every box
    the tracker output for it, predicted ones included, before pruning and trimming: the
    evaluations' ranking of the tracks, which the decayed scores of predicted boxes make a
    good one, survives the cuts; or from its matched boxes' scores: ``mean``, ``max``,
    ``length`` (mean x (1 - exp(-n / length_scale)), n matched boxes); or ``none``: keep the
    per-frame scores (see the README)."""

    mode: Literal["none", "output", "mean", "max", "length"] = "output"
    #: frames (``length`` mode)
    length_scale: PositiveFloat = 20.0


class OfflineConfig(_Section):
    """Post-processing of each whole scene after tracking (easypoly.offline), for offline use
    such as auto-labelling; off by default (the tracker is online)."""

    enabled: bool = False
    smoothing: OfflineSmoothingConfig = OfflineSmoothingConfig()
    gaps: OfflineGapsConfig = OfflineGapsConfig()
    prune: OfflinePruneConfig = OfflinePruneConfig()
    rescore: OfflineRescoreConfig = OfflineRescoreConfig()

    def params(self, classes: tuple[str, ...]) -> OfflineParams:
        """The :class:`easypoly.offline.OfflineParams` for ``classes`` (whatever ``enabled``)."""
        from easypoly.offline import OfflineParams, SmoothingParams

        s = self.smoothing
        smoothing = None
        if s.enabled:
            smoothing = SmoothingParams(
                accel_noise=s.accel_noise.resolve(classes),
                position_std=s.position_std.resolve(classes),
                yaw_accel_noise=s.yaw_accel_noise.resolve(classes),
                yaw_std=s.yaw_std.resolve(classes),
                z_accel_noise=s.z_accel_noise,
                z_std=s.z_std,
            )
        return OfflineParams(
            smoothing=smoothing,
            max_gap=self.gaps.max_gap if self.gaps.enabled else 0,
            gap_score_scale=self.gaps.score_scale,
            prune_min_length=self.prune.min_length if self.prune.enabled else 0,
            prune_min_score=self.prune.min_score,
            trim_tail=self.prune.enabled and self.prune.trim_tail,
            rescore=self.rescore.mode,
            rescore_length_scale=self.rescore.length_scale,
        )


# ----------------------------------------------------------------------------- root


class TrackerConfig(_Section):
    """Everything the tracker needs; build with :func:`easypoly.config.load_config`."""

    #: classes the tracker handles (others are dropped at input)
    classes: tuple[str, ...] = NUSCENES_TRACKING_CLASSES
    preprocess: PreprocessConfig = PreprocessConfig()
    motion: MotionConfig = MotionConfig()
    filter: FilterConfig = FilterConfig()
    association: AssociationConfig = AssociationConfig()
    lifecycle: LifecycleConfig = LifecycleConfig()
    offline: OfflineConfig = OfflineConfig()

    @field_validator("classes")
    @classmethod
    def _known_classes(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if not value:
            raise ValueError("at least one class is needed")
        for name in value:
            if name not in CLASS_NAMES:
                raise ValueError(f"unknown class {name!r} (known: {', '.join(CLASS_NAMES)})")
        if len(set(value)) != len(value):
            raise ValueError(f"classes are repeated: {list(value)}")
        return value

    @model_validator(mode="after")
    def _every_class_resolves(self) -> TrackerConfig:
        for path, per_class in _per_class_fields(self):
            missing = [name for name in self.classes if not per_class.has(name)]
            if missing:
                raise ValueError(f"{path} has no value for {', '.join(missing)} and no default")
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
