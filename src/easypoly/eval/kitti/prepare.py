"""Per-class data of the KITTI 3D MOT evaluation: rows loaded by the class rules, ignore
flags, tracks' scores and the candidate gt / tracker pairs with their 3D IoU."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from easypoly.datasets.kitti.files import KittiObjects
from easypoly.errors import InputError
from easypoly.eval.kitti.iou import iou_3d_camera

#: Class -> (substrings that load a row, the neighbouring (ignored) type).
CLASS_RULES: dict[str, tuple[tuple[str, ...], str | None]] = {
    "car": (("car", "van"), "van"),
    "pedestrian": (("pedestrian", "person_sitting"), "person_sitting"),
    "cyclist": (("cyclist",), None),
}


@dataclass
class ClassData:
    """One class over the whole split: flat gt / tracker boxes and candidate pairs."""

    gt_frame: np.ndarray  # global frame index per gt box, boxes sorted by frame
    gt_traj: np.ndarray  # trajectory index per gt box
    gt_ignored: np.ndarray
    tr_frame: np.ndarray
    tr_track: np.ndarray  # global track index per tracker box
    tr_id: np.ndarray  # the id written in the file
    tr_ignorable: np.ndarray  # neighbouring class, too small or inside DontCare
    track_scores: list[np.ndarray]  # per track, its boxes' scores in file order (frame-sorted)
    cand_gt: np.ndarray  # candidate pairs (IoU >= threshold): gt box, tracker box, IoU
    cand_tr: np.ndarray
    cand_iou: np.ndarray
    traj_order: np.ndarray = field(init=False)  # gt boxes sorted by (trajectory, frame)

    def __post_init__(self) -> None:
        self.traj_order = np.lexsort((self.gt_frame, self.gt_traj))


def _loaded(objects: KittiObjects, substrings: tuple[str, ...], drop_dont_care: bool) -> np.ndarray:
    lower = np.char.lower(objects.obj_type.astype(str))
    dont_care = lower == "dontcare"
    keep = np.zeros(len(objects), dtype=bool)
    for s in substrings:
        keep |= np.char.find(lower, s) >= 0
    keep &= ~dont_care & (objects.track_id != -1)
    return keep if drop_dont_care else keep | dont_care


def _frame_pairs(frame_a: np.ndarray, frame_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All (i, j) with frame_a[i] == frame_b[j]; both inputs sorted ascending."""
    if len(frame_a) == 0 or len(frame_b) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    start = np.searchsorted(frame_b, frame_a, side="left")
    stop = np.searchsorted(frame_b, frame_a, side="right")
    count = stop - start
    i = np.repeat(np.arange(len(frame_a)), count)
    offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    return i, start[i] + offset


def prepare_class(
    labels: dict[str, KittiObjects],
    results: dict[str, KittiObjects],
    seqmap: list[tuple[str, int]],
    cls: str,
    threshold: float,
    min_height: float,
) -> ClassData:
    substrings, neighbour = CLASS_RULES[cls]
    gts, trs, dcs, track_scores = [], [], [], []
    frame_base, track_base, traj_base = 0, 0, 0
    for seq, n_frames in seqmap:
        gt, tr = labels[seq], results[seq]
        for objects, kind in ((gt, "labels"), (tr, "results")):
            if len(objects) and objects.frame.max() >= n_frames + 1:
                raise InputError(
                    f"sequence {seq} {kind}: frame {objects.frame.max()} beyond the seqmap's "
                    f"{n_frames} frames"
                )
        g_all = gt.take(_loaded(gt, substrings, drop_dont_care=False))
        is_dc = np.char.lower(g_all.obj_type.astype(str)) == "dontcare"
        g, dc = g_all.take(~is_dc), g_all.take(is_dc)
        t = tr.take(_loaded(tr, substrings, drop_dont_care=True))
        t = t.take(np.argsort(t.frame, kind="stable"))
        key = np.stack([t.frame, t.track_id], 1)
        if len(t) and len(np.unique(key, axis=0)) != len(t):
            raise InputError(f"sequence {seq} results: a (frame, id) pair repeats for class {cls}")
        _, traj = np.unique(g.track_id, return_inverse=True)
        ids, track = np.unique(t.track_id, return_inverse=True)
        scores = np.where(np.isnan(t.score), -1.0, t.score)
        order = np.argsort(track, kind="stable")
        splits = np.cumsum(np.bincount(track, minlength=len(ids)))[:-1]
        track_scores += np.split(scores[order], splits) if len(ids) else []
        gts.append((g, g.frame + frame_base, traj + traj_base))
        trs.append((t, t.frame + frame_base, track + track_base))
        dcs.append((dc, dc.frame + frame_base))
        frame_base += n_frames + 1
        track_base += len(ids)
        traj_base += int(traj.max()) + 1 if len(traj) else 0

    g = KittiObjects.concat([x[0] for x in gts])
    gf = np.concatenate([x[1] for x in gts]) if gts else np.zeros(0, dtype=np.int64)
    gtraj = np.concatenate([x[2] for x in gts]) if gts else np.zeros(0, dtype=np.int64)
    t = KittiObjects.concat([x[0] for x in trs])
    tf = np.concatenate([x[1] for x in trs]) if trs else np.zeros(0, dtype=np.int64)
    ttrack = np.concatenate([x[2] for x in trs]) if trs else np.zeros(0, dtype=np.int64)
    dc = KittiObjects.concat([x[0] for x in dcs])
    dcf = np.concatenate([x[1] for x in dcs]) if dcs else np.zeros(0, dtype=np.int64)
    go, to, do = (np.argsort(f, kind="stable") for f in (gf, tf, dcf))
    g, gf, gtraj = g.take(go), gf[go], gtraj[go]
    t, tf, ttrack = t.take(to), tf[to], ttrack[to]
    dc, dcf = dc.take(do), dcf[do]

    lower_gt = np.char.lower(g.obj_type.astype(str))
    gt_ignored = (g.occluded > 2) | (g.truncated.astype(np.int64) > 0)
    lower_tr = np.char.lower(t.obj_type.astype(str))
    ignorable = np.abs(t.bbox[:, 1] - t.bbox[:, 3]) <= min_height
    if neighbour is not None:
        gt_ignored |= lower_gt == neighbour
        ignorable |= lower_tr == neighbour
    ti, di = _frame_pairs(tf, dcf)
    if len(ti):
        ioa = _box_ioa_pairs(t.bbox[ti], dc.bbox[di])
        ignorable |= np.bincount(ti[ioa > 0.5], minlength=len(t)) > 0

    gi, tj = _frame_pairs(gf, tf)
    # Cheap rejection: BEV centres farther apart than the sum of the half diagonals.
    radius_g = 0.5 * np.hypot(g.dimensions[:, 1], g.dimensions[:, 2])
    radius_t = 0.5 * np.hypot(t.dimensions[:, 1], t.dimensions[:, 2])
    d = g.location[gi][:, [0, 2]] - t.location[tj][:, [0, 2]]
    near = np.hypot(d[:, 0], d[:, 1]) <= radius_g[gi] + radius_t[tj] + 1e-6
    gi, tj = gi[near], tj[near]
    iou = iou_3d_camera(
        g.location[gi], g.dimensions[gi], g.rotation_y[gi],
        t.location[tj], t.dimensions[tj], t.rotation_y[tj],
    )  # fmt: skip
    valid = 1.0 - iou <= 1.0 - threshold
    return ClassData(
        gt_frame=gf,
        gt_traj=gtraj,
        gt_ignored=gt_ignored,
        tr_frame=tf,
        tr_track=ttrack,
        tr_id=t.track_id,
        tr_ignorable=ignorable,
        track_scores=track_scores,
        cand_gt=gi[valid],
        cand_tr=tj[valid],
        cand_iou=iou[valid],
    )


def _box_ioa_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P,) intersection over the area of ``a`` for paired 2D boxes (0 when they do not meet)."""
    w = np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0])
    h = np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1])
    meet = (w > 0) & (h > 0)
    area = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    return np.where(meet, w * h / np.where(meet, area, 1.0), 0.0)


__all__ = ["CLASS_RULES", "ClassData", "prepare_class"]
