"""Config section of the whole-scene post-processing (``offline``, :mod:`easypoly.offline`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np

from easypoly.config.fields import (
    NonNegInt,
    PositiveFloat,
    PositiveFloatPerClass,
    PositiveInt,
    Threshold,
    UnitFloat,
    _Section,
)

if TYPE_CHECKING:
    from easypoly.offline import OfflineParams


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
    #: longest gap filled (frames). 12: chosen on the train conditions with the rest of the
    #: offline defaults (benchmarks/robust_check.py; see OfflineRescoreConfig)
    max_gap: PositiveInt = 12
    #: a filled box scores this x the lower score of the two boxes around its gap
    score_scale: UnitFloat = 1.0


class OfflinePruneConfig(_Section):
    """Removal of tracks with fewer than ``min_length`` matched boxes *and* a mean matched-box
    score below ``min_score``."""

    enabled: bool = True
    min_length: PositiveInt = 2
    min_score: Threshold = 0.1
    #: also drop each track's predicted boxes after its last matched box (off: scored in the
    #: camera's view they are mostly true, the object still there and its detections missed)
    trim_tail: bool = False


class OfflineRescoreConfig(_Section):
    """A track score for every box of a track, blended with the box's own: from its matched
    boxes' scores, ``mean`` (default), ``max``, ``length`` (mean x (1 - exp(-n /
    length_scale)), n matched boxes); ``output``, the mean score of every box the tracker
    output for it, predicted ones included, before pruning; or ``none``: keep the per-frame
    scores. Mean, a = 0.35, with gaps of up to 12 frames filled at score scale 1 and no tail
    trimming: chosen on the train conditions (benchmarks/robust_check.py, offline objective
    +9.14 before, +11.38 after, pedestrian gain +10.37 -> +11.78; see the README)."""

    mode: Literal["none", "output", "mean", "max", "length"] = "mean"
    #: frames (``length`` mode)
    length_scale: PositiveFloat = 20.0
    #: a in [0, 1]: each box scores track^(1 - a) x own^a, its own score the tracker's (or a
    #: filled box's): the ranking within a track survives; 0: every box the track's score
    frame_weight: UnitFloat = 0.35


class OfflineRecoverConfig(_Section):
    """The scene's detections the tracker left unused, taken into tracks before their first box
    and after their last one (easypoly.offline.recover): each track is walked back (``head``
    frames at most) and forward (``tail``) at its velocity, taking at each frame the nearest
    unused detection of its class within ``gate`` metres, until more than ``max_miss`` frames
    in a row have none. Head 8, gate 3 m, no tail: chosen on the train conditions
    (benchmarks/robust_check.py: offline objective +7.06 without recovery, +7.21 at head 4 and
    gate 2 m, +7.70 at head 8 or 16 and gate 3 m, +6.94 at gate 4 m, +7.58 with tail 8)."""

    enabled: bool = True
    head: NonNegInt = 8
    tail: NonNegInt = 0
    #: BEV centre distance (m) from the track's predicted centre
    gate: PositiveFloatPerClass = 3.0
    #: detections scored below are not used
    min_score: Threshold = 0.0
    max_miss: NonNegInt = 1


class OfflineConfig(_Section):
    """Post-processing of each whole scene after tracking (easypoly.offline), for offline use
    such as auto-labelling; off by default (the tracker is online)."""

    enabled: bool = False
    smoothing: OfflineSmoothingConfig = OfflineSmoothingConfig()
    gaps: OfflineGapsConfig = OfflineGapsConfig()
    prune: OfflinePruneConfig = OfflinePruneConfig()
    rescore: OfflineRescoreConfig = OfflineRescoreConfig()
    recover: OfflineRecoverConfig = OfflineRecoverConfig()
    #: boxes added before each track's first one, extrapolated back at its velocity (0: none)
    extend_head: NonNegInt = 0

    def params(self, classes: tuple[str, ...]) -> OfflineParams:
        """The :class:`easypoly.offline.OfflineParams` for ``classes`` (whatever ``enabled``)."""
        from easypoly.offline import OfflineParams, RecoverParams, SmoothingParams
        from easypoly.preprocess._classes import per_class_array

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
        r = self.recover
        recover = None
        if r.enabled and (r.head or r.tail):
            gate = per_class_array(r.gate.resolve(classes), np.inf, "offline.recover.gate")
            recover = RecoverParams(r.head, r.tail, gate, r.min_score, r.max_miss)
        return OfflineParams(
            smoothing=smoothing,
            max_gap=self.gaps.max_gap if self.gaps.enabled else 0,
            gap_score_scale=self.gaps.score_scale,
            prune_min_length=self.prune.min_length if self.prune.enabled else 0,
            prune_min_score=self.prune.min_score,
            trim_tail=self.prune.enabled and self.prune.trim_tail,
            rescore=self.rescore.mode,
            rescore_length_scale=self.rescore.length_scale,
            rescore_frame_weight=self.rescore.frame_weight,
            extend_head=self.extend_head,
            recover=recover,
        )
