"""The online tracker: runs the injected stages on one frame at a time over one track table.

``Tracker(config).step(timestamp, detections) -> TrackBoxes``; ``dt`` comes from the
timestamps. Every live track of every class is a row of one
:class:`~easypoly.tracking.table.TrackTable` (no Python object per track); dead tracks are
removed every frame, so memory is bounded by the number of live tracks. Frame stages
(``Tracker.stage_seconds`` accumulates their time): ``preprocess`` (score filter, NMS) ->
``predict`` -> ``cost`` (the tracks' boxes and the pair costs of every association stage) ->
``match`` -> ``update`` (Kalman + size filter) -> ``lifecycle`` (scores, births, deaths) ->
``output``. See ``docs/architecture.md`` for the files of each stage.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from easypoly.boxes import Boxes
from easypoly.config.schema import TrackerConfig
from easypoly.errors import InputError
from easypoly.tracking.builder import build_stages
from easypoly.tracking.stages import Stages
from easypoly.tracking.table import TrackTable
from easypoly.tracks import TrackBoxes

__all__ = ["STAGES", "Tracker"]

#: Names of the per-frame stages timed in :attr:`Tracker.stage_seconds`.
STAGES = ("preprocess", "predict", "cost", "match", "update", "lifecycle", "output")


class Tracker:
    """Online multi-class 3D tracker (see the module docstring for the stages).

    Args:
        config: a :class:`~easypoly.config.schema.TrackerConfig` (e.g. ``load_config("easypoly")``).
        stage_clock: the clock that times the stages (seconds; default wall time,
            ``time.perf_counter``; ``time.process_time`` gives CPU time).
        stages: the components (default: :func:`~easypoly.tracking.builder.build_stages` of
            ``config``).

    Attributes:
        stage_seconds: seconds (of ``stage_clock``) spent in each stage of :data:`STAGES` since
            construction.
        num_ids_issued: number of track ids handed out since the last :meth:`reset`
            (ids are ``0 .. num_ids_issued - 1``).
        table: the live tracks.
    """

    def __init__(
        self,
        config: TrackerConfig,
        *,
        stage_clock: Callable[[], float] = time.perf_counter,
        stages: Stages | None = None,
    ) -> None:
        self.config = config
        self.stages = build_stages(config) if stages is None else stages
        self._clock = stage_clock
        self.stage_seconds = dict.fromkeys(STAGES, 0.0)
        self.reset()

    def reset(self) -> None:
        """Forget every track and the clock; ids start again at 0."""
        s = self.stages
        self.table = TrackTable.empty(s.state_dim, s.window, s.n_groups)
        self._next_id = 0
        self._frame_index = 0
        self._last_time: float | None = None

    @property
    def num_ids_issued(self) -> int:
        return self._next_id

    @property
    def num_tracks(self) -> int:
        """Live tracks (tentative ones included)."""
        return len(self.table)

    def state_nbytes(self) -> int:
        """Bytes held by the live-track arrays (bounded by the number of live tracks)."""
        return self.table.nbytes

    def step(self, timestamp: float, detections: Boxes) -> TrackBoxes:
        """Track one frame: detections at ``timestamp`` (s) -> the frame's output tracks.

        Raises:
            InputError: the timestamp does not increase, or a detection has a non-finite value.
        """
        clock, stages = self._clock, self.stages
        t0 = clock()
        dt = 0.0 if self._last_time is None else float(timestamp) - self._last_time
        if self._last_time is not None and not dt > 0.0:
            raise InputError(
                f"timestamps must increase: {timestamp} after {self._last_time} (frame "
                f"{self._frame_index})"
            )
        dets = stages.preprocess(detections, self._frame_index)
        t1 = clock()
        table = self.table
        if dt > 0.0:
            stages.predict(table, dt)
        t2 = clock()
        trk7 = stages.predict.boxes(table)
        label = dets.boxes.label
        matches = stages.associate(dets.det7, label, dets.n_high, trk7, table.label, clock, t2)
        t3 = clock()
        stages.update(table, dets, matches.det, matches.trk)
        t4 = clock()
        table, show, born = stages.lifecycle(
            table, dets, matches.det, matches.trk, self._frame_index, self._next_id
        )
        self.table = table
        self._next_id += born
        t5 = clock()
        out = stages.output(table, show)
        t6 = clock()
        self._last_time = float(timestamp)
        self._frame_index += 1
        sec = self.stage_seconds
        sec["preprocess"] += t1 - t0
        sec["predict"] += t2 - t1
        sec["cost"] += matches.cost_seconds
        sec["match"] += matches.match_seconds
        sec["update"] += t4 - t3
        sec["lifecycle"] += t5 - t4
        sec["output"] += t6 - t5
        return out
