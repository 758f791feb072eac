"""Offline post-processing of tracked scenes (auto-labelling): RTS smoothing, gap filling,
pruning, recovery of unused detections and track-level rescoring, run after a whole scene
has been tracked."""

from easypoly.offline.postprocess import (
    RESCORE_MODES,
    OfflineParams,
    SmoothingParams,
    postprocess,
)
from easypoly.offline.recover import RecoverParams, recover
from easypoly.offline.smoothing import rts_constant_velocity, unwrap_masked

__all__ = [
    "RESCORE_MODES",
    "OfflineParams",
    "RecoverParams",
    "SmoothingParams",
    "postprocess",
    "recover",
    "rts_constant_velocity",
    "unwrap_masked",
]
