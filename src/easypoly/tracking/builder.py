"""Builder: a :class:`~easypoly.config.schema.TrackerConfig` -> the tracker's stages.

Per-class config values become (n_classes,) tables by class id (looked up by label each
frame); classes sharing a motion filter become one filter group; where classes disagree on
a life-cycle value that :func:`easypoly.lifecycle.advance` takes as a scalar (``min_hit``,
the score update), the life-cycle stage is patched to handle it per class.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from easypoly.association import AssociationStage, Cascade, PerClassMatcher, pair_matcher
from easypoly.classes import CLASS_ID, class_names, register_classes
from easypoly.config.schema import TrackerConfig, for_class
from easypoly.filters import SizeFilter, TrackFilter
from easypoly.geometry.registry import get_metric
from easypoly.lifecycle.scores import UPDATE_MODES
from easypoly.preprocess import ScoreFilter
from easypoly.tracking.groups import FilterGroup, MotionGroups
from easypoly.tracking.lifecycle import LifecycleStage, birth_template
from easypoly.tracking.output import OutputStage
from easypoly.tracking.predict import PredictStage
from easypoly.tracking.preprocess import PreprocessStage
from easypoly.tracking.stages import Stages
from easypoly.tracking.update import UpdateStage

__all__ = ["build_stages"]


def build_stages(config: TrackerConfig) -> Stages:
    """Every stage of a tracker for ``config``; its per-class tables span the class vocabulary
    as it stands, after the config's classes are registered."""
    register_classes(config.classes)
    groups = _motion_groups(config)
    size_filters, size_of_class = _size_filters(config)
    window = max(f.window for f in size_filters)
    window_of_class = np.ones(_n_classes(), dtype=np.int64)
    mean_of_class = np.zeros(_n_classes(), dtype=bool)
    tracked = size_of_class >= 0
    window_of_class[tracked] = np.array([f.window for f in size_filters])[size_of_class[tracked]]
    means = np.array([f.mode == "mean" for f in size_filters])
    mean_of_class[tracked] = means[size_of_class[tracked]]
    preprocess, association = _preprocess(config), _cascade(config)
    return Stages(
        preprocess=preprocess,
        predict=PredictStage(groups, config.motion.coast),
        associate=association,
        update=UpdateStage(groups, window_of_class, mean_of_class),
        lifecycle=_lifecycle(config, groups, window_of_class, window),
        output=OutputStage(groups, _hits_tau(config), config.lifecycle.output_mean_weight),
        state_dim=groups.state_dim,
        window=window,
        n_groups=len(groups.groups),
    )


def _n_classes() -> int:
    """Length of the per-class tables: every class id known now."""
    return len(CLASS_ID)


def _hits_tau(config: TrackerConfig) -> np.ndarray:
    """(n_classes,) ``lifecycle.hits_tau`` by class id (0: no hit-count factor)."""
    tau = config.lifecycle.hits_tau
    return np.array([for_class(tau, c) for c in class_names()], dtype=np.float64)


def _per_class(values: dict[str, float], fill: float = np.nan) -> np.ndarray:
    """(n_classes,) float: ``values`` by class id, ``fill`` elsewhere."""
    out = np.full(_n_classes(), fill, dtype=np.float64)
    for name, value in values.items():
        out[CLASS_ID[name]] = value
    return out


def _preprocess(config: TrackerConfig) -> PreprocessStage:
    classes = config.classes
    pre, low = config.preprocess, config.association.low_score
    class_enabled = np.zeros(_n_classes(), dtype=bool)
    class_enabled[[CLASS_ID[c] for c in classes]] = True
    return PreprocessStage(
        class_enabled=class_enabled,
        score_filter=pre.score_filter(classes),
        low_filter=ScoreFilter(low.min_score.resolve(classes)) if low.enabled else None,
        nms=pre.nms_filter(classes),
        sigmoid=pre.score_transform == "sigmoid",
    )


def _motion_groups(config: TrackerConfig) -> MotionGroups:
    """Classes grouped by equal motion filters: each group is one batch."""
    by_filter: dict[TrackFilter, list[int]] = {}
    for name in config.classes:
        track_filter = config.filter.track_filter(config.motion.build(name))
        by_filter.setdefault(track_filter, []).append(CLASS_ID[name])
    groups = tuple(FilterGroup(tuple(ids), f) for f, ids in by_filter.items())
    group_of_class = np.full(_n_classes(), -1, dtype=np.int64)
    for g, group in enumerate(groups):
        group_of_class[list(group.class_ids)] = g
    return MotionGroups(groups, group_of_class, config.motion.measure_velocity)


def _size_filters(config: TrackerConfig) -> tuple[tuple[SizeFilter, ...], np.ndarray]:
    """The distinct size filters and the index of each class id's filter (-1: not tracked)."""
    filters: dict[SizeFilter, int] = {}
    of_class = np.full(_n_classes(), -1, dtype=np.int64)
    for name in config.classes:
        of_class[CLASS_ID[name]] = filters.setdefault(config.filter.size_filter(name), len(filters))
    return tuple(filters), of_class


def _cascade(config: TrackerConfig) -> Cascade:
    classes, assoc = config.classes, config.association
    first_matcher = _matcher(assoc.matcher, classes)
    s1, s2, low = assoc.stage1, assoc.stage2, assoc.low_score
    first = _stage(s1.metric, s1.threshold, s1.gate_distance, first_matcher, classes)
    second = None
    if s2.enabled:
        matcher = pair_matcher(s2.matcher) if s2.matcher else first_matcher
        second = _stage(s2.metric, s2.threshold, s2.gate_distance, matcher, classes)
    low_stage = None
    if low.enabled:
        matcher = _matcher(low.matcher, classes) if low.matcher else first_matcher
        low_stage = _stage(low.metric, low.threshold, low.gate_distance, matcher, classes)
    return Cascade(first, second, low_stage)


def _stage(metric, threshold, gate: float, matcher, classes: tuple[str, ...]) -> AssociationStage:
    """An association stage of per-class ``metric`` and ``threshold`` config values."""
    names = metric.resolve(classes)
    metrics = tuple(get_metric(m) for m in sorted(set(names.values())))
    index = {m.name: i for i, m in enumerate(metrics)}
    metric_of_class = np.zeros(_n_classes(), dtype=np.int64)
    for name, m in names.items():
        metric_of_class[CLASS_ID[name]] = index[m]
    threshold_of_class = _per_class(threshold.resolve(classes))
    return AssociationStage(metric_of_class, metrics, threshold_of_class, gate, matcher)


def _matcher(value, classes: tuple[str, ...]):
    """The pair matcher of a matcher config value (one name, or one per class: then one
    solve per distinct matcher, in name order, each over its classes' pairs)."""
    names = {name: for_class(value, name) for name in classes}
    if len(set(names.values())) == 1:
        return pair_matcher(next(iter(names.values())))
    parts = []
    for matcher in sorted(set(names.values())):
        of_class = np.zeros(_n_classes(), dtype=bool)
        of_class[[CLASS_ID[c] for c, m in names.items() if m == matcher]] = True
        parts.append((pair_matcher(matcher), of_class))
    return PerClassMatcher(tuple(parts))


def _lifecycle(
    config: TrackerConfig, groups: MotionGroups, window_of_class: np.ndarray, window: int
) -> LifecycleStage:
    """Per-class life-cycle tables, and the patches where classes disagree on a value that
    :func:`easypoly.lifecycle.advance` takes as one for all tracks."""
    params = {CLASS_ID[c]: config.lifecycle.params(c) for c in config.classes}
    shared = next(iter(params.values()))
    max_age = np.ones(_n_classes(), dtype=np.int64)
    decay = np.zeros(_n_classes())
    death_threshold = np.full(_n_classes(), -np.inf)
    min_hit = np.ones(_n_classes(), dtype=np.int64)
    punish_num = np.zeros(_n_classes(), dtype=np.int64)
    update_code = np.zeros(_n_classes(), dtype=np.int64)
    for cid, p in params.items():
        max_age[cid] = p.max_age
        decay[cid] = p.decay
        death_threshold[cid] = p.death_threshold
        min_hit[cid] = p.min_hit
        punish_num[cid] = p.punish_num
        update_code[cid] = UPDATE_MODES.index(p.update_mode)
    per_class_update = len({int(update_code[cid]) for cid in params}) > 1
    per_class_min_hit = len({p.min_hit for p in params.values()}) > 1
    if per_class_update:  # the stage computes the updated scores, advance copies them
        shared = replace(shared, update_mode="detection")
    if per_class_min_hit:  # confirmed by the stage after advance, which then never confirms
        shared = replace(shared, min_hit=np.iinfo(np.int64).max)
    return LifecycleStage(
        groups=groups,
        params=shared,
        max_age=max_age,
        decay=decay,
        death_threshold=death_threshold,
        min_hit=min_hit,
        punish_num=punish_num,
        update_code=update_code if per_class_update else None,
        per_class_min_hit=per_class_min_hit,
        birth_ints=birth_template(window_of_class, groups.group_of_class),
        window=window,
    )
