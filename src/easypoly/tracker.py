"""The public home of :class:`Tracker` (built in :mod:`easypoly.tracking`)."""

from easypoly.tracking.tracker import STAGES, Tracker

__all__ = ["STAGES", "Tracker"]
