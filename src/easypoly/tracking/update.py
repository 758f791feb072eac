"""Update stage: Kalman update of the matched tracks, then their size filters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from easypoly.boxes import Box7
from easypoly.filters.size import push_estimate
from easypoly.tracking.groups import MotionGroups
from easypoly.tracking.stages import FrameDetections
from easypoly.tracking.table import TrackTable

__all__ = ["UpdateStage"]


@dataclass(frozen=True, eq=False)
class UpdateStage:
    """Updates matched tracks group by group (confidence-weighted, adaptive R) and pushes their
    detections' z, w, l, h into the size filters.

    Attributes:
        groups: the filter groups.
        window_of_class: (n_classes,) int64 size-filter window of each class id.
        mean_of_class: (n_classes,) bool, the class's size filter takes the mean (else median).
    """

    groups: MotionGroups
    window_of_class: np.ndarray
    mean_of_class: np.ndarray

    def __call__(
        self, table: TrackTable, dets: FrameDetections, m_det: np.ndarray, m_trk: np.ndarray
    ) -> None:
        """Update tracks ``m_trk`` (M,) with detections ``m_det`` (M,) of ``dets``, in place."""
        if m_det.size == 0:
            return
        order = np.argsort(m_trk)
        m_trk, m_det = m_trk[order], m_det[order]
        table.det[m_trk] = dets.source[m_det]
        cuts = np.searchsorted(m_trk, table.bounds).tolist()
        det7, velocity = dets.det7, dets.boxes.velocity
        z_all = self.groups.measurement(det7, velocity, m_det)
        score_all = dets.boxes.score[m_det]
        x, P = table.x, table.P
        r_scale, length, size = table.r_scale, table.length, table.size
        full_dim = self.groups.state_dim
        for i, group in enumerate(self.groups.groups):
            c0, c1 = cuts[i], cuts[i + 1]
            if c1 == c0:
                continue
            rows = m_trk[c0:c1]
            s = group.state_dim
            full = s == full_dim  # plain row indexing is faster than rows + slices
            xs, Ps = (x[rows], P[rows]) if full else (x[rows, :s], P[rows, :s, :s])
            z = z_all[c0:c1]
            if group.filters_box:  # its own measurement, with z, w, l, h
                z = group.model.measurement(det7[m_det[c0:c1]], velocity[m_det[c0:c1]])
            result, r_new = group.filter.update(
                xs, Ps, z, score_all[c0:c1], r_scale[rows], length=length[rows]
            )
            if full:
                x[rows], P[rows] = result.x, result.P
            else:
                x[rows, :s], P[rows, :s, :s] = result.x, result.P
            r_scale[rows] = r_new
        label = table.label[m_trk]
        size[m_trk] = push_estimate(
            table.size_buf,
            table.size_count,
            table.size_head,
            m_trk,
            det7[m_det, Box7.Z_SIZE],
            self.window_of_class[label],
            self.mean_of_class[label],
        )
        for i, group in enumerate(self.groups.groups):  # models that filter z, w, l, h themselves
            if group.filters_box and cuts[i + 1] > cuts[i]:
                rows = m_trk[cuts[i] : cuts[i + 1]]
                size[rows] = group.model.box_size(x[rows, : group.state_dim])
