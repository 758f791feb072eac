"""Tracking KITTI sequences: detections in, result rows (camera frame, projected 2D boxes) out."""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from easypoly.classes import class_names
from easypoly.datasets.kitti.calib import KittiCalibration, read_calib
from easypoly.datasets.kitti.detection_files import ScoreScale, read_detection_split
from easypoly.datasets.kitti.files import KittiObjects, read_seqmap, write_results
from easypoly.datasets.kitti.frames import (
    CLASS_TO_KITTI_TYPE,
    KITTI_IMAGE_SIZE,
    ground_to_camera,
    objects_to_boxes,
    observation_angle,
    project_to_image,
)
from easypoly.errors import InputError

#: KITTI tracking frame rate (Hz): frame f is at time f / KITTI_FRAME_RATE seconds.
KITTI_FRAME_RATE = 10.0
#: result-file score columns: the tracker's score in each frame (online), or each track's mean
SCORE_MODES = ("frame", "track")
#: result-file 2D boxes: the projection of each written 3D box, or the 2D box of the detection
#: last matched to its track (AB3DMOT's files: stale while the track is predicted)
BOX2D_MODES = ("projected", "detection")
#: result-file score scale: the tracker's own (probabilities), or the detector's, the sigmoid
#: undone where the reader applied it (logits for PointRCNN, which AB3DMOT writes)
SCORE_OUTPUTS = ("tracker", "detector")
#: the logits written for ``"detector"`` lie within +-this (probabilities 0 and 1 have none)
MAX_LOGIT = 36.0
#: track-level scores are multiples of this, so that any number of copies sums exactly
TRACK_SCORE_STEP = 2.0**-32


def track_level_scores(objects: KittiObjects) -> KittiObjects:
    """Rows with every score replaced by the mean score of its track (type and id), rounded to
    a multiple of :data:`TRACK_SCORE_STEP`.

    The KITTI 3D MOT protocol ranks tracks by their mean score anyway; writing that mean makes
    the ranking explicit, and the rounding makes it exact in binary, so the reference
    evaluation's repeated re-averaging (see :mod:`easypoly.eval.kitti.mot`) leaves it unchanged:
    ``n`` copies of ``k * 2**-32`` sum exactly while ``n * |score| < 2**21``.
    """
    if not len(objects.frame):
        return objects
    mean = _track_mean_scores(objects)
    return replace(objects, score=np.round(mean / TRACK_SCORE_STEP) * TRACK_SCORE_STEP)


def detector_scale_scores(
    objects: KittiObjects,
    score_scale: ScoreScale | None,
    pairs: tuple[np.ndarray, np.ndarray] | None = None,
) -> KittiObjects:
    """Rows with their scores back in the detector's scale where ``score_scale`` says the reader
    mapped logits through the sigmoid, unchanged otherwise. Row by row, so it keeps a score
    column online.

    ``pairs``: (scores as the tracker saw them, scores as written) of the sequence's detections;
    a row whose score is exactly a detection's (the matched detection's score, kept while
    predicted) gets that detection's score as written, bit for bit; the others get the logit
    (clipped to +-:data:`MAX_LOGIT`).
    """
    if score_scale is None or score_scale.scale != "logit" or not len(objects.frame):
        return objects
    p = np.asarray(objects.score, dtype=np.float64)
    with np.errstate(divide="ignore"):
        out = np.clip(np.nan_to_num(np.log(p) - np.log1p(-p)), -MAX_LOGIT, MAX_LOGIT)
    if pairs is not None and len(pairs[0]):
        seen, written = (np.asarray(a, dtype=np.float64) for a in pairs)
        order = np.lexsort((written, seen))
        seen, written = seen[order], written[order]
        first = np.r_[True, seen[1:] != seen[:-1]]
        last = np.r_[seen[1:] != seen[:-1], True]
        keys, low, high = seen[first], written[first], written[last]
        at = np.clip(np.searchsorted(keys, p), 0, len(keys) - 1)
        # a value the tracker saw for two different written scores stays a logit
        hit = (keys[at] == p) & (low[at] == high[at])
        out = np.where(hit, low[at], out)
    return replace(objects, score=out)


def _track_mean_scores(objects: KittiObjects) -> np.ndarray:
    """(N,) the mean score of each row's track (rows grouped by type and id)."""
    _, type_code = np.unique(objects.obj_type, return_inverse=True)
    ids = objects.track_id - objects.track_id.min()
    _, track = np.unique(type_code * (int(ids.max()) + 1) + ids, return_inverse=True)
    return (np.bincount(track, weights=objects.score) / np.bincount(track))[track]


def tracks_to_objects(
    frame: int,
    boxes,
    ids: np.ndarray,
    calib: KittiCalibration,
    image_size=KITTI_IMAGE_SIZE,
    bbox: np.ndarray | None = None,
) -> KittiObjects:
    """One frame of tracker output (ground-plane Boxes + ids) -> result rows in camera terms;
    2D boxes projected from the 3D ones, or ``bbox`` (N, 4) where given."""
    location, dimensions, rotation_y = ground_to_camera(boxes.center, boxes.size, boxes.yaw)
    if bbox is None:
        bbox, _ = project_to_image(location, dimensions, rotation_y, calib.P2, image_size)
    n = len(boxes)
    known = class_names()
    names = [CLASS_TO_KITTI_TYPE.get(known[i]) for i in boxes.label]
    if any(name is None for name in names):
        raise InputError(f"frame {frame}: tracker output has a class KITTI has no type for")
    return KittiObjects(
        frame=np.full(n, frame, dtype=np.int64),
        track_id=np.asarray(ids, dtype=np.int64),
        obj_type=np.array(names, dtype="<U16"),
        truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64),
        alpha=observation_angle(location, rotation_y),
        bbox=bbox,
        dimensions=dimensions,
        location=location,
        rotation_y=rotation_y,
        score=np.asarray(boxes.score, dtype=np.float64),
    )


def confident_tracks(objects: KittiObjects, min_score: Mapping[str, float]) -> KittiObjects:
    """The rows of the tracks (type and id) whose mean score is at least ``min_score[type]``
    (KITTI type names, e.g. ``{"Car": 0.9}``); rows of other types are kept as they are.

    This is the 3D MOT protocol's own score rule applied once, for evaluations that take every
    box as given (HOTA / CLEAR on 2D boxes): pick the threshold on train, apply it on val.
    """
    if not len(objects.frame):
        return objects
    mean = _track_mean_scores(objects)
    keep = np.ones(len(objects.frame), dtype=bool)
    for kitti_type, threshold in min_score.items():
        is_type = objects.obj_type == kitti_type
        keep[is_type] = mean[is_type] >= threshold
    return objects.take(keep)


def track_sequence(
    tracker,
    detections: KittiObjects,
    n_frames: int,
    calib: KittiCalibration,
    box2d: str = "projected",
) -> KittiObjects:
    """Run ``tracker`` (reset first) over frames ``0 .. n_frames - 1`` -> all result rows.

    ``box2d`` (:data:`BOX2D_MODES`): ``"detection"`` writes the 2D box of the detection last
    matched to each track (where the tracker reports it: not after offline post-processing,
    whose boxes are projected).

    ``tracker`` is an :class:`easypoly.tracker.Tracker`; frame f is stepped at time f / 10 s.
    With its config's ``offline.enabled`` the sequence's tracks are post-processed
    (:func:`easypoly.offline.postprocess`) before they become rows.
    """
    tracker.reset()
    boxes = objects_to_boxes(detections)
    frames = detections.frame[np.isin(detections.obj_type, list(CLASS_TO_KITTI_TYPE.values()))]
    if len(frames) and frames.max() >= n_frames:
        raise InputError(f"detections: frame {frames.max()} beyond the seqmap's {n_frames} frames")
    order = np.argsort(frames, kind="stable")
    bounds = np.searchsorted(frames[order], np.arange(n_frames + 1))
    inputs = [boxes.take(order[bounds[f] : bounds[f + 1]]) for f in range(n_frames)]
    tracks = [tracker.step(f / KITTI_FRAME_RATE, inputs[f]) for f in range(n_frames)]
    offline = tracker.config.offline
    if offline.enabled:
        from easypoly.offline import postprocess

        times = np.arange(n_frames) / KITTI_FRAME_RATE
        tracks = postprocess(tracks, times, offline.params(tracker.config.classes), inputs)
    if box2d not in BOX2D_MODES:
        raise ValueError(f"box2d must be one of {', '.join(BOX2D_MODES)}, got {box2d!r}")
    det_bbox = None
    if box2d == "detection":
        bbox_rows = detections.bbox[
            np.isin(detections.obj_type, list(CLASS_TO_KITTI_TYPE.values()))
        ]
        det_bbox = _detection_boxes(tracks, bbox_rows[order], bounds, calib)
    out = [
        tracks_to_objects(f, r.boxes, r.ids, calib, bbox=None if det_bbox is None else det_bbox[f])
        for f, r in enumerate(tracks)
        if len(r)
    ]
    return KittiObjects.concat(out)


def _detection_boxes(tracks, bbox_rows: np.ndarray, bounds: np.ndarray, calib) -> list:
    """Per frame, the (N, 4) 2D box of the detection last matched to each output track
    (``bbox_rows``: the detections' boxes in frame order, frame f at ``bounds[f]:bounds[f+1]``);
    projected where the tracker gives no detection index."""
    last: dict[int, np.ndarray] = {}
    out = []
    for f, r in enumerate(tracks):
        location, dimensions, rotation_y = ground_to_camera(
            r.boxes.center, r.boxes.size, r.boxes.yaw
        )
        bbox, _ = project_to_image(location, dimensions, rotation_y, calib.P2, KITTI_IMAGE_SIZE)
        if r.detection is not None:
            for i, (track_id, det) in enumerate(
                zip(r.ids.tolist(), r.detection.tolist(), strict=True)
            ):
                if det >= 0:
                    last[track_id] = bbox_rows[bounds[f] + det]
                if track_id in last:
                    bbox[i] = last[track_id]
        out.append(bbox)
    return out


@dataclass(frozen=True)
class TrackRun:
    """What :func:`track_split` did: sequences, frames, and tracker wall seconds."""

    sequences: list[str]
    frames: int
    seconds: float

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("inf")


class SplitInputs(list):
    """What :func:`load_split_inputs` returns: a list of (sequence, n_frames, detections,
    calibration), plus ``score_scale`` (:class:`ScoreScale`), how the scores were read, and
    ``score_pairs``: per sequence, (detection scores as read, as written), for
    :func:`detector_scale_scores`."""

    score_scale: ScoreScale
    score_pairs: dict[str, tuple[np.ndarray, np.ndarray]]


def load_split_inputs(
    detections_dir: str | os.PathLike[str],
    seqmap_path: str | os.PathLike[str],
    calib_dir: str | os.PathLike[str],
    score: str = "auto",
) -> SplitInputs:
    """(sequence, n_frames, detections, calibration) for every sequence of the seqmap.

    ``score``: the detection score scale
    (:data:`easypoly.datasets.kitti.detection_files.SCORE_CHOICES`), decided once over all
    sequences and classes (:func:`read_detection_split`).
    """
    seqmap = read_seqmap(seqmap_path)
    calibs = {}
    for seq, _ in seqmap:
        calib_path = Path(calib_dir) / f"{seq}.txt"
        if not calib_path.is_file():
            raise InputError(f"{calib_path}: calibration of sequence {seq} is missing")
        calibs[seq] = read_calib(calib_path)
    raw: dict[str, np.ndarray] = {}
    detections, scale = read_detection_split(
        detections_dir, [s for s, _ in seqmap], score=score, raw_scores=raw
    )
    out = SplitInputs((seq, n, detections[seq], calibs[seq]) for seq, n in seqmap)
    out.score_scale = scale
    out.score_pairs = {seq: (detections[seq].score, raw[seq]) for seq, _ in seqmap}
    return out


def track_split(
    config,
    inputs,
    out_dir: str | os.PathLike[str] | None,
    scores: str = "frame",
    box2d: str = "projected",
    score_out: str = "tracker",
) -> tuple[dict, TrackRun]:
    """Track every sequence of ``inputs`` (see :func:`load_split_inputs`) with a fresh tracker.

    ``scores``: ``"frame"`` keeps the tracker's score of each frame (what an online user
    sees); ``"track"`` gives every row its track's mean (:func:`track_level_scores`; offline,
    after the sequence; with ``config.offline.enabled``: the mean of the post-processed scores,
    made exact in binary).
    ``box2d``: the 2D boxes written (:data:`BOX2D_MODES`, see :func:`track_sequence`).
    ``score_out`` (:data:`SCORE_OUTPUTS`): ``"detector"`` writes each score in the detections'
    own scale (:func:`detector_scale_scores` with ``inputs.score_scale`` and
    ``inputs.score_pairs``), before any track-level averaging. Writes ``out_dir/<seq>.txt``
    and ``out_dir/config.yaml`` when ``out_dir`` is given, all together after the last
    sequence (:func:`write_split_results`). Returns ({seq: rows}, TrackRun); TrackRun.seconds counts
    tracking (offline post-processing included), no file I/O.
    """
    from easypoly.tracker import Tracker

    if scores not in SCORE_MODES:
        raise ValueError(f"scores must be one of {', '.join(SCORE_MODES)}, got {scores!r}")
    if score_out not in SCORE_OUTPUTS:
        raise ValueError(f"score_out must be one of {', '.join(SCORE_OUTPUTS)}, got {score_out!r}")
    scale = getattr(inputs, "score_scale", None) if score_out == "detector" else None
    pairs = getattr(inputs, "score_pairs", {})
    tracker = Tracker(config)
    results, seconds, frames = {}, 0.0, 0
    for seq, n_frames, detections, calib in inputs:
        t0 = time.perf_counter()
        results[seq] = track_sequence(tracker, detections, n_frames, calib, box2d)
        seconds += time.perf_counter() - t0
        frames += n_frames
        results[seq] = detector_scale_scores(results[seq], scale, pairs.get(seq))
        if scores == "track":
            results[seq] = track_level_scores(results[seq])
    if out_dir is not None:
        write_split_results(out_dir, results, config)
    return results, TrackRun([s for s, *_ in inputs], frames, seconds)


#: left in a results folder while :func:`write_split_results` renames its files into place:
#: found afterwards, the run was killed there and the folder may mix two runs
INCOMPLETE_MARKER = "INCOMPLETE"


def write_split_results(
    out_dir: str | os.PathLike[str], results: Mapping[str, KittiObjects], config=None
) -> list[Path]:
    """Write ``out_dir/<seq>.txt`` for every sequence and ``out_dir/config.yaml`` (``config``,
    when given) as one set: all files are written as temporaries first and renamed together
    (:class:`easypoly.io_utils.OutputSet`), with :data:`INCOMPLETE_MARKER` in the folder
    meanwhile. An error or interruption before that leaves the folder as it was."""
    from easypoly.io_utils import OutputSet

    out = Path(out_dir)
    marker_text = (
        f"easypoly kitti track (pid {os.getpid()}) was stopped while renaming its results into "
        "this folder: its files may mix two runs. Run it again.\n"
    )
    with OutputSet(marker=out / INCOMPLETE_MARKER, marker_text=marker_text) as outputs:
        for seq, rows in results.items():
            write_results(outputs.stage(out / f"{seq}.txt"), rows)
        if config is not None:
            from easypoly.config.loader import config_to_yaml

            outputs.write_text(out / "config.yaml", config_to_yaml(config))
        return outputs.commit()
