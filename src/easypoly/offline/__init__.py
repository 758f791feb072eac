"""Offline post-processing of tracked scenes (auto-labelling): RTS smoothing, gap filling,
pruning and track-level rescoring, run after a whole scene has been tracked."""

from easypoly.offline.postprocess import (
    RESCORE_MODES,
    OfflineParams,
    SmoothingParams,
    postprocess,
)
from easypoly.offline.smoothing import rts_constant_velocity, unwrap_masked

__all__ = [
    "RESCORE_MODES",
    "OfflineParams",
    "SmoothingParams",
    "postprocess",
    "rts_constant_velocity",
    "unwrap_masked",
]
