"""Config sections of the per-frame stages: preprocess, motion, filter, association, lifecycle."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import Field, model_validator

from easypoly.config.fields import (
    _NUMBER,
    DEFAULT_KEY,
    FloatPerClass,
    MatcherName,
    MatcherOrPerClass,
    MetricPerClass,
    MotionPerClass,
    NonNegFloat,
    NonNegFloatOrPerClass,
    NonNegFloatPerClass,
    NonNegIntOrPerClass,
    ParamsPerClass,
    PositiveFloat,
    PositiveFloatPerClass,
    PositiveIntOrPerClass,
    PositiveIntPerClass,
    ScoreUpdateOrPerClass,
    SizeModePerClass,
    UnitFloat,
    _Section,
    for_class,
)

if TYPE_CHECKING:
    from easypoly.filters import SizeFilter, TrackFilter
    from easypoly.lifecycle import LifecycleParams
    from easypoly.motion import MotionModel
    from easypoly.preprocess import NMS, CircleNMS, ScoreFilter, SoftNMS


# ----------------------------------------------------------------------------- pre-processing


#: NMS kinds of the pre-processing (``preprocess.nms.kind``)
NMSKind = Literal["greedy", "scale", "circle", "soft", "hierarchical"]
#: CenterPoint's nuScenes Circle NMS radii (m): the square roots of its ``min_radius`` (which it
#: compares with squared distances): car 4, truck 12, bus / trailer 10, motorcycle / bicycle
#: 0.85, pedestrian 0.175; cyclist as bicycle; any other class none (-1)
CENTERPOINT_CIRCLE_RADIUS = {
    "default": -1.0,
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
    #: the factors compound from step to step (within the clamp); false: each step scales the
    #: configured R and Q by its own factor alone (the paper's "R is the original R")
    accumulate: bool = True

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
    hits_tau: NonNegFloatOrPerClass = 0.0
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
