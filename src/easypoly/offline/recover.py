"""Offline recovery of detections the tracker left unused, before each track's first box and
after its last one.

A track starts on a detection that passes the score filter, so an object whose first
detections scored low (far away, coming out of occlusion) is tracked from its first strong one
on, and online there is no way back. Offline the earlier frames are known: walking back from a
track's first box at its velocity, frame by frame, the nearest unused detection of its class
within ``gate`` metres (BEV centre distance) of the predicted centre continues the track; the
walk goes on from that detection and stops after more than ``max_miss`` frames in a row
without one, or after ``frames`` frames. The same walk runs forward from each track's last box.

Unused: not the detection of any output box (``TrackBoxes.detection``) and not within ``gate``
of any output or recovered box of its class in that frame (a duplicate of a tracked object
stays unused). Tracks claim detections nearest first; a recovered box is the detection itself,
a measurement for the smoother like any matched box.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from easypoly.association.matchers import greedy
from easypoly.boxes import Boxes


@dataclass(frozen=True)
class RecoverParams:
    """``head_frames``, ``tail_frames``: the longest walk back from a track's first box and
    forward from its last one (frames; 0 = that side off). ``gate`` (C,) metres per class id,
    ``min_score``: detections scored below are never used; ``max_miss``: frames in a row a
    walk may cross without a detection."""

    head_frames: int
    tail_frames: int
    gate: np.ndarray
    min_score: float = 0.0
    max_miss: int = 1


@dataclass(frozen=True)
class Recovered:
    """The recovered boxes: ``boxes`` (M rows, the detections), ``ids`` (M,) their tracks'
    ids, ``frame`` (M,) their frames."""

    boxes: Boxes
    ids: np.ndarray
    frame: np.ndarray


def recover(
    boxes: Boxes,
    ids: np.ndarray,
    frame: np.ndarray,
    detections: Sequence[Boxes],
    used: Sequence[np.ndarray],
    times: np.ndarray,
    params: RecoverParams,
) -> Recovered:
    """The detections recovered for the tracks of one scene (module docstring).

    Args:
        boxes, ids, frame: the scene's output rows (N rows; ``frame`` (N,) frame indices).
        detections: T Boxes, the tracker's input per frame.
        used: T int arrays, the indices into ``detections[f]`` of detections already in a track.
        times: (T,) seconds.
        params: how far, how close.
    """
    n_frames = len(detections)
    free = [np.ones(len(d), dtype=bool) for d in detections]
    for f, index in enumerate(used):
        free[f][index[index >= 0]] = False
    taken_center: list[list[np.ndarray]] = [[] for _ in range(n_frames)]
    taken_label: list[list[np.ndarray]] = [[] for _ in range(n_frames)]
    order = np.argsort(frame, kind="stable")
    bounds = np.searchsorted(frame[order], np.arange(n_frames + 1))
    for f in range(n_frames):
        rows = order[bounds[f] : bounds[f + 1]]
        taken_center[f].append(boxes.center[rows, :2])
        taken_label[f].append(boxes.label[rows])
    uid, track = np.unique(ids, return_inverse=True)
    out_rows: list[tuple[int, np.ndarray, np.ndarray]] = []  # (frame, detection rows, ids)
    for direction, limit in ((-1, params.head_frames), (1, params.tail_frames)):
        if limit <= 0 or not uid.size:
            continue
        end = np.full(uid.size, -1 if direction > 0 else n_frames)
        (np.maximum if direction > 0 else np.minimum).at(end, track, frame)
        at = np.full(uid.size, -1)
        is_end = frame == end[track]
        at[track[is_end]] = np.flatnonzero(is_end)
        _walk(
            direction, limit, end, boxes.take(at), uid, detections, free, taken_center,
            taken_label, times, params, out_rows,
        )  # fmt: skip
    if not out_rows:
        return Recovered(Boxes.empty(), np.zeros(0, np.int64), np.zeros(0, np.int64))
    return Recovered(
        Boxes.concat([detections[f].take(rows) for f, rows, _ in out_rows]),
        np.concatenate([i for _, _, i in out_rows]),
        np.concatenate([np.full(rows.size, f) for f, rows, _ in out_rows]),
    )


def _walk(
    direction: int,
    limit: int,
    end: np.ndarray,
    anchor: Boxes,
    uid: np.ndarray,
    detections: Sequence[Boxes],
    free: list[np.ndarray],
    taken_center: list[list[np.ndarray]],
    taken_label: list[list[np.ndarray]],
    times: np.ndarray,
    params: RecoverParams,
    out_rows: list[tuple[int, np.ndarray, np.ndarray]],
) -> None:
    """Walk every track from its ``end`` frame (K,) in ``direction`` (-1: back, +1: forward),
    all tracks at once, frame by frame, from the ``anchor`` boxes (K rows) at their velocity;
    append what is recovered to ``out_rows`` and ``taken_*`` (so no walk takes it again)."""
    n_frames = len(detections)
    center = anchor.center[:, :2].copy()
    at_time = times[end].copy()
    velocity, label = anchor.velocity, anchor.label
    gate = params.gate[label]
    misses = np.zeros(uid.size, dtype=np.int64)
    frames = range(n_frames - 1, -1, -1) if direction < 0 else range(n_frames)
    for f in frames:
        steps = direction * (f - end)
        walking = np.flatnonzero((steps >= 1) & (steps <= limit) & (misses <= params.max_miss))
        if not walking.size:
            continue
        dets = detections[f]
        cand = np.flatnonzero(free[f] & (dets.score >= params.min_score))
        if cand.size:
            cand = cand[~_near_taken(dets, cand, taken_center[f], taken_label[f], params.gate)]
        found = np.zeros(walking.size, dtype=bool)
        if cand.size:
            guess = center[walking] + velocity[walking] * (times[f] - at_time[walking])[:, None]
            d = np.linalg.norm(dets.center[cand, None, :2] - guess[None, :, :], axis=2)
            ok = (dets.label[cand][:, None] == label[walking][None, :]) & (
                d <= gate[walking][None, :]
            )
            pairs = greedy(np.where(ok, d, np.inf)).matches  # nearest first
            pick_det, pick_trk = pairs[:, 0], pairs[:, 1]
            if pick_trk.size:
                k, rows = walking[pick_trk], cand[pick_det]
                found[pick_trk] = True
                center[k] = dets.center[rows, :2]
                at_time[k] = times[f]
                taken_center[f].append(dets.center[rows, :2])
                taken_label[f].append(dets.label[rows])
                out_rows.append((f, rows, uid[k]))
        misses[walking] = np.where(found, 0, misses[walking] + 1)


def _near_taken(
    dets: Boxes,
    cand: np.ndarray,
    taken_center: list[np.ndarray],
    taken_label: list[np.ndarray],
    gate: np.ndarray,
) -> np.ndarray:
    """(len(cand),) True where a candidate detection lies within its class's gate of a taken
    box of its class."""
    centers, labels = np.concatenate(taken_center), np.concatenate(taken_label)
    if not labels.size:
        return np.zeros(cand.size, dtype=bool)
    d = np.linalg.norm(dets.center[cand, None, :2] - centers[None, :, :], axis=2)
    same = dets.label[cand][:, None] == labels[None, :]
    return np.any(same & (d <= gate[dets.label[cand]][:, None]), axis=1)
