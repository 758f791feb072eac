"""Track life-cycle as arrays: births, confirmation, deaths and the output rule.

One :class:`LifeState` holds N tracks (typically one class group). A frame runs::

    state = predict(state, params)                 # every track: one more frame unobserved
    ...association...
    state = update(state, matched, det_scores, params)
    dead = deaths(state, params)
    out = output_mask(state, params)

or all of it at once with :func:`step`, which also appends the births (or, in place on a
track table's columns, :func:`advance`).

Semantics:

* A track is born from an unmatched detection with ``hits = 1``. It is *confirmed* (output)
  once ``hits >= min_hit``; with ``warmup``, tracks born in the first ``min_hit`` frames of a
  scene (frame index < min_hit) are confirmed at birth. ``min_hit = 1`` confirms every birth.
* A tentative (unconfirmed) track dies at its first missed frame (``tentative_death``
  ``"first_miss"``), or, with ``"max_age"``, by ``max_age`` like a confirmed one (AB3DMOT).
* A track dies when it has missed ``max_age`` consecutive frames, or when its score statistic
  is below ``death_threshold``: the online *average* of its score over every frame it lived
  (predicted frames included), or its *latest* score.
* Output: confirmed tracks that are matched, new, or unmatched for at most ``punish_num``
  predicted frames.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from easypoly.classes import CLASS_ID, class_name
from easypoly.lifecycle.scores import (
    PredictMode,
    UpdateMode,
    online_mean,
    predict_scores,
    update_scores,
)

__all__ = [
    "DeathMode",
    "FrameLife",
    "LifeState",
    "LifecycleParams",
    "TentativeDeath",
    "advance",
    "birth",
    "deaths",
    "output_mask",
    "per_track_values",
    "predict",
    "step",
    "update",
]

DeathMode = Literal["average", "latest"]
TentativeDeath = Literal["first_miss", "max_age"]
_FIELDS = ("hits", "misses", "age", "confirmed", "score", "score_mean")


@dataclass(frozen=True, slots=True)
class LifecycleParams:
    """Life-cycle parameters of one class group (array values broadcast over its tracks).

    Attributes:
        min_hit: matched frames (birth included) needed for confirmation, >= 1.
        max_age: consecutive missed frames after which a track dies, >= 1.
        decay: score decay factor per predicted frame.
        predict_mode: ``"multiply"`` or ``"minus"`` (:func:`~easypoly.lifecycle.predict_scores`).
        update_mode: ``"detection"``, ``"multiply"`` or ``"parallel"``.
        death_mode: ``"average"`` or ``"latest"`` score compared with ``death_threshold``.
        death_threshold: score below which a track dies.
        punish_num: unmatched confirmed tracks are output for at most this many frames.
        warmup: confirm at birth in the first ``min_hit`` frames of a scene.
        tentative_death: ``"first_miss"`` (an unconfirmed track dies when first missed) or
            ``"max_age"`` (only by ``max_age``, still matchable meanwhile).
    """

    min_hit: int = 1
    max_age: int | np.ndarray = 10
    decay: float | np.ndarray = 0.5
    predict_mode: PredictMode = "multiply"
    update_mode: UpdateMode = "parallel"
    death_mode: DeathMode = "average"
    death_threshold: float | np.ndarray = 0.04
    punish_num: int = 1
    warmup: bool = True
    tentative_death: TentativeDeath = "first_miss"

    def __post_init__(self) -> None:
        if self.min_hit < 1:
            raise ValueError(f"min_hit must be >= 1, got {self.min_hit}")
        if np.any(np.asarray(self.max_age) < 1):
            raise ValueError(f"max_age must be >= 1, got {self.max_age}")
        if self.punish_num < 0:
            raise ValueError(f"punish_num must be >= 0, got {self.punish_num}")
        if self.death_mode not in ("average", "latest"):
            raise ValueError(f"unknown death mode {self.death_mode!r}; known: average, latest")
        if self.tentative_death not in ("first_miss", "max_age"):
            raise ValueError(
                f"unknown tentative death {self.tentative_death!r}; known: first_miss, max_age"
            )


@dataclass(frozen=True, slots=True, eq=False)
class LifeState:
    """Life-cycle state of N tracks; every field is an (N,) array.

    Attributes:
        hits: int64 matched frames, birth included.
        misses: int64 consecutive frames without a match (0 when matched this frame).
        age: int64 frames since birth (0 in the birth frame).
        confirmed: bool, the track has reached ``min_hit`` (or was born in the warm-up).
        score: float64 current track score.
        score_mean: float64 online average of ``score`` over the ``age + 1`` frames lived.
    """

    hits: np.ndarray
    misses: np.ndarray
    age: np.ndarray
    confirmed: np.ndarray
    score: np.ndarray
    score_mean: np.ndarray

    def __post_init__(self) -> None:
        n = np.shape(self.hits)[0] if np.ndim(self.hits) == 1 else -1
        for name in _FIELDS:
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"LifeState.{name} has shape {np.shape(getattr(self, name))}")

    def __len__(self) -> int:
        return int(self.hits.shape[0])

    @classmethod
    def empty(cls) -> LifeState:
        """No tracks."""
        z = np.zeros(0, dtype=np.int64)
        return cls(z, z.copy(), z.copy(), np.zeros(0, bool), np.zeros(0), np.zeros(0))

    def take(self, index: np.ndarray) -> LifeState:
        """Tracks selected by an int index or bool mask."""
        return LifeState(*(getattr(self, f)[index] for f in _FIELDS))

    def replace(self, **fields: np.ndarray) -> LifeState:
        """A copy with some fields replaced."""
        return LifeState(**{f: fields.get(f, getattr(self, f)) for f in _FIELDS})

    @staticmethod
    def concat(states: Sequence[LifeState]) -> LifeState:
        """Tracks of several states, in order."""
        if not states:
            return LifeState.empty()
        return LifeState(*(np.concatenate([getattr(s, f) for s in states]) for f in _FIELDS))


def birth(
    det_scores: np.ndarray, min_hit: int = 1, frame_index: int = 0, warmup: bool = True
) -> LifeState:
    """New tracks from the scores (B,) of unmatched detections.

    ``frame_index`` is the index of the current frame in its scene (0 = first); with
    ``warmup`` tracks born while ``frame_index < min_hit`` are confirmed at once.
    """
    score = np.asarray(det_scores, dtype=np.float64).reshape(-1).copy()
    b = score.size
    confirmed = min_hit <= 1 or (warmup and frame_index < min_hit)
    return LifeState(
        hits=np.ones(b, np.int64),
        misses=np.zeros(b, np.int64),
        age=np.zeros(b, np.int64),
        confirmed=np.full(b, confirmed),
        score=score,
        score_mean=score.copy(),
    )


def predict(state: LifeState, params: LifecycleParams) -> LifeState:
    """Every track one frame older and unobserved so far: age and misses + 1, score decayed."""
    return state.replace(
        age=state.age + 1,
        misses=state.misses + 1,
        score=predict_scores(state.score, params.decay, params.predict_mode),
    )


def update(
    state: LifeState, matched: np.ndarray, det_scores: np.ndarray, params: LifecycleParams
) -> LifeState:
    """Apply the frame's matches to a predicted state.

    Args:
        state: the output of :func:`predict` for this frame.
        matched: (M,) indices of the matched tracks (distinct).
        det_scores: (M,) scores of their detections.
        params: life-cycle parameters (``update_mode``, ``min_hit``).

    Matched tracks get ``misses = 0``, ``hits + 1`` and the updated score; every track's
    average score then takes in its current score; tracks reaching ``min_hit`` are confirmed.
    """
    matched = np.asarray(matched, dtype=np.int64).reshape(-1)
    det_scores = np.asarray(det_scores, dtype=np.float64).reshape(-1)
    if matched.size != det_scores.size:
        raise ValueError(f"{matched.size} matched tracks but {det_scores.size} detection scores")
    hits = state.hits.copy()
    misses = state.misses.copy()
    score = state.score.copy()
    hits[matched] += 1
    misses[matched] = 0
    score[matched] = update_scores(score[matched], det_scores, params.update_mode)
    return state.replace(
        hits=hits,
        misses=misses,
        score=score,
        score_mean=online_mean(state.score_mean, state.age + 1, score),
        confirmed=state.confirmed | (hits >= params.min_hit),
    )


def advance(
    hits: np.ndarray,
    misses: np.ndarray,
    age: np.ndarray,
    confirmed: np.ndarray,
    score: np.ndarray,
    score_mean: np.ndarray,
    matched: np.ndarray,
    det_scores: np.ndarray,
    params: LifecycleParams,
    *,
    decay: np.ndarray | None = None,
    max_age: np.ndarray | None = None,
    death_threshold: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`predict`, :func:`update` and :func:`deaths` of N tracks *in place* on their columns.

    The six (N,) arrays (the :class:`LifeState` fields; they may be strided views, e.g. columns
    of a track table, and ``confirmed`` may be bool or 0/1 integers) are overwritten with the
    updated state; ``matched`` (M,) distinct track indices, ``det_scores`` (M,) their detection
    scores. ``decay``, ``max_age``, ``death_threshold`` (N,), when given, replace the values of
    ``params`` (e.g. per-track values of a multi-class table). Returns the (N,) bool deaths.
    Same arithmetic as the three functions, so the results are identical.
    """
    decay = params.decay if decay is None else decay
    max_age = params.max_age if max_age is None else max_age
    death_threshold = params.death_threshold if death_threshold is None else death_threshold
    age += 1
    misses += 1
    score[...] = predict_scores(score, decay, params.predict_mode)
    if matched.size:
        hits[matched] += 1
        misses[matched] = 0
        score[matched] = update_scores(score[matched], det_scores, params.update_mode)
    score_mean[...] = online_mean(score_mean, age + 1, score)
    confirmed |= hits >= params.min_hit
    stat = score_mean if params.death_mode == "average" else score
    dead = (misses >= max_age) | (stat < death_threshold)
    if params.tentative_death == "first_miss":
        dead |= (confirmed == 0) & (misses > 0)
    return dead


def deaths(state: LifeState, params: LifecycleParams) -> np.ndarray:
    """(N,) bool: tracks that die this frame (after :func:`update`)."""
    stat = state.score_mean if params.death_mode == "average" else state.score
    dead = (state.misses >= params.max_age) | (stat < params.death_threshold)
    if params.tentative_death == "first_miss":
        dead |= ~state.confirmed & (state.misses > 0)
    return dead


def output_mask(state: LifeState, params: LifecycleParams) -> np.ndarray:
    """(N,) bool: confirmed tracks matched or new (misses 0) or unmatched for at most
    ``punish_num`` frames."""
    return state.confirmed & (state.misses <= params.punish_num)


@dataclass(frozen=True, slots=True, eq=False)
class FrameLife:
    """Outcome of one :func:`step`.

    Attributes:
        state: the surviving old tracks (in their order) followed by the births.
        keep: (N_old,) bool, which old tracks survive (apply it to the caller's own arrays).
        output: (len(state),) bool, which tracks of ``state`` to output this frame.
        n_births: number of tracks appended at the end of ``state``.
    """

    state: LifeState
    keep: np.ndarray
    output: np.ndarray
    n_births: int


def step(
    state: LifeState,
    matched: np.ndarray,
    matched_det_scores: np.ndarray,
    birth_scores: np.ndarray,
    params: LifecycleParams,
    frame_index: int,
) -> FrameLife:
    """One frame of life-cycle: predict, update, deaths, births, output.

    Args:
        state: tracks as they were after the previous frame (N_old).
        matched: (M,) indices of the tracks matched this frame.
        matched_det_scores: (M,) scores of their detections.
        birth_scores: (B,) scores of the detections that start tracks.
        params: life-cycle parameters.
        frame_index: index of this frame in its scene (0 = first), for the warm-up rule.
    """
    matched = np.asarray(matched, dtype=np.int64).reshape(-1)
    matched_det_scores = np.asarray(matched_det_scores, dtype=np.float64).reshape(-1)
    if matched.size != matched_det_scores.size:
        raise ValueError(
            f"{matched.size} matched tracks but {matched_det_scores.size} detection scores"
        )
    cols = [getattr(state, f).copy() for f in _FIELDS]
    keep = ~advance(*cols, matched, matched_det_scores, params)
    born = birth(birth_scores, params.min_hit, frame_index, params.warmup)
    new_state = LifeState(
        *(np.concatenate([c[keep], getattr(born, f)]) for c, f in zip(cols, _FIELDS, strict=True))
    )
    return FrameLife(new_state, keep, output_mask(new_state, params), len(born))


def per_track_values(
    labels: np.ndarray, values: Mapping[str, float], dtype: type = np.float64
) -> np.ndarray:
    """(N,) per-track parameter from class ids ``labels`` (N,) and ``{class name: value}``.

    Raises ``KeyError`` naming a class that occurs in ``labels`` but has no value.
    """
    labels = np.asarray(labels, dtype=np.int64).reshape(-1)
    table = np.zeros(len(CLASS_ID), dtype=dtype)
    present = np.zeros(len(CLASS_ID), dtype=bool)
    for name, value in values.items():
        cid = CLASS_ID[name]
        table[cid] = value
        present[cid] = True
    missing = np.unique(labels[~present[labels]])
    if missing.size:
        raise KeyError(f"no value for class {class_name(int(missing[0]))!r}")
    return table[labels]
