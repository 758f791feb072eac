"""The tracker by role: track table, filter groups, frame stages, builder, Tracker."""

from easypoly.tracking.builder import build_stages
from easypoly.tracking.stages import FrameDetections, Stages
from easypoly.tracking.table import TrackTable
from easypoly.tracking.tracker import STAGES, Tracker

__all__ = ["STAGES", "FrameDetections", "Stages", "TrackTable", "Tracker", "build_stages"]
