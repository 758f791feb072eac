"""HOTA, CLEAR and identity metrics for KITTI 2D boxes (the TrackEval ``Kitti2DBox`` protocol).

Semantics follow TrackEval 1.3.0 (``Kitti2DBox`` with the ``HOTA``, ``CLEAR`` and ``Identity``
metrics), written afresh here and checked against it in the tests:

* ground truth: rows with track id >= 0; ``DontCare`` rows are ignore regions. The class
  evaluated (``car`` or ``pedestrian``) has one distractor class (``Van``, resp. ``Person``).
* per frame, tracker boxes of the class are matched to ground truth of the class and its
  distractor (Hungarian on 2D IoU, pairs with IoU >= 0.5); tracker boxes matched to a
  distractor, or to ground truth with occlusion > 2 or truncation > 0, are removed; unmatched
  tracker boxes with height <= 25 px, or with more than half their area inside a ``DontCare``
  region, are removed; then those ground-truth rows are removed too.
* HOTA / DetA / AssA / LocA are averaged over alpha = 0.05, 0.10, ..., 0.95; CLEAR (MOTA, MOTP,
  IDSW, Frag, ...) and IDF1 use IoU >= 0.5. Sequences combine by summing counts.

All figures are fractions in [0, 1] (multiply by 100 for the usual table).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from easypoly.datasets.kitti.files import KittiObjects, read_labels, read_results, read_seqmap
from easypoly.errors import InputError

_EPS = np.finfo(np.float64).eps
#: HOTA localisation thresholds.
ALPHAS = np.arange(0.05, 0.99, 0.05)

#: KITTI type (lower case) -> TrackEval class id.
_CLASS_ID = {
    "car": 1,
    "van": 2,
    "truck": 3,
    "pedestrian": 4,
    "person": 5,
    "cyclist": 6,
    "tram": 7,
    "misc": 8,
    "dontcare": 9,
}
#: Evaluated class -> its distractor classes.
DISTRACTORS = {"car": ("van",), "pedestrian": ("person",)}


@dataclass(frozen=True, slots=True)
class Sequence2D:
    """One preprocessed sequence: per frame, contiguous gt / tracker ids and their 2D IoUs."""

    gt_ids: list[np.ndarray]
    tracker_ids: list[np.ndarray]
    similarity: list[np.ndarray]  # (G_t, T_t) 2D IoU
    num_gt_ids: int
    num_tracker_ids: int
    num_gt_dets: int
    num_tracker_dets: int


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M, N) IoU of ``x1 y1 x2 y2`` boxes (zero-area boxes have IoU 0)."""
    lo = np.maximum(a[:, None, :2], b[None, :, :2])
    hi = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.maximum(hi - lo, 0.0), axis=2)
    area_a = np.prod(a[:, 2:] - a[:, :2], axis=1)
    area_b = np.prod(b[:, 2:] - b[:, :2], axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    inter[area_a <= _EPS, :] = 0.0
    inter[:, area_b <= _EPS] = 0.0
    inter[union <= _EPS] = 0.0
    return inter / np.where(union <= _EPS, 1.0, union)


def box_ioa(a: np.ndarray, regions: np.ndarray) -> np.ndarray:
    """(M, R) intersection of boxes ``a`` with ``regions`` over the area of ``a``."""
    lo = np.maximum(a[:, None, :2], regions[None, :, :2])
    hi = np.minimum(a[:, None, 2:], regions[None, :, 2:])
    inter = np.prod(np.maximum(hi - lo, 0.0), axis=2)
    area = np.prod(a[:, 2:] - a[:, :2], axis=1)
    out = np.zeros_like(inter)
    ok = area > _EPS
    out[ok] = inter[ok] / area[ok, None]
    return out


def _class_ids(objects: KittiObjects, path: str) -> np.ndarray:
    lower = np.char.lower(objects.obj_type.astype(str))
    bad = ~np.isin(lower, list(_CLASS_ID))
    if bad.any():
        raise InputError(f"{path}: unknown object type {objects.obj_type[np.argmax(bad)]!r}")
    return np.array([_CLASS_ID[t] for t in lower], dtype=np.int64)


def _split_frames(frame: np.ndarray, n_frames: int) -> list[np.ndarray]:
    order = np.argsort(frame, kind="stable")
    bounds = np.searchsorted(frame[order], np.arange(n_frames + 1))
    return [order[bounds[t] : bounds[t + 1]] for t in range(n_frames)]


def preprocess_sequence(
    gt: KittiObjects, tracker: KittiObjects, n_frames: int, cls: str, where: str = ""
) -> Sequence2D:
    """Apply the Kitti2DBox preprocessing to one sequence for class ``cls`` (car, pedestrian)."""
    from scipy.optimize import linear_sum_assignment

    if cls not in DISTRACTORS:
        raise ValueError(f"HOTA class must be one of {', '.join(DISTRACTORS)}, got {cls!r}")
    for objects, kind in ((gt, "labels"), (tracker, "results")):
        if len(objects) and objects.frame.max() >= n_frames:
            raise InputError(
                f"{where} {kind}: frame {objects.frame.max()} beyond the seqmap's {n_frames} frames"
            )
    gt_class = _class_ids(gt, f"{where} labels")
    tr_class = _class_ids(tracker, f"{where} results")
    cls_id = _CLASS_ID[cls]
    distractors = [_CLASS_ID[d] for d in DISTRACTORS[cls]]
    dont_care = gt_class == _CLASS_ID["dontcare"]
    gt_keep = ~dont_care & (gt.track_id >= 0) & np.isin(gt_class, [cls_id, *distractors])
    tr_keep = (tracker.track_id >= 0) & (tr_class == cls_id)
    truncation = gt.truncated.astype(np.int64)
    gt_frames = _split_frames(gt.frame, n_frames)
    dc_frames = [idx[dont_care[idx]] for idx in gt_frames]
    gt_frames = [idx[gt_keep[idx]] for idx in gt_frames]
    tr_frames = [idx[tr_keep[idx]] for idx in _split_frames(tracker.frame, n_frames)]

    gt_ids, tr_ids, sims = [], [], []
    for t in range(n_frames):
        g, k = gt_frames[t], tr_frames[t]
        sim = box_iou(gt.bbox[g], tracker.bbox[k])
        removed = np.zeros(len(k), dtype=bool)
        unmatched = np.ones(len(k), dtype=bool)
        if len(g) and len(k):
            score = np.where(sim < 0.5 - _EPS, 0.0, sim)
            rows, cols = linear_sum_assignment(-score)
            ok = score[rows, cols] > _EPS
            rows, cols = rows[ok], cols[ok]
            bad_gt = (
                np.isin(gt_class[g[rows]], distractors)
                | (gt.occluded[g[rows]] > 2)
                | (truncation[g[rows]] > 0)
            )
            removed[cols[bad_gt]] = True
            unmatched[cols] = False
        cand = np.nonzero(unmatched)[0]
        boxes = tracker.bbox[k[cand]]
        small = boxes[:, 3] - boxes[:, 1] <= 25 + _EPS
        in_dc = np.any(box_ioa(boxes, gt.bbox[dc_frames[t]]) > 0.5 + _EPS, axis=1)
        removed[cand[small | in_dc]] = True
        g_eval = (gt.occluded[g] <= 2) & (truncation[g] <= 0) & (gt_class[g] == cls_id)
        gt_ids.append(gt.track_id[g[g_eval]])
        tr_ids.append(tracker.track_id[k[~removed]])
        sims.append(sim[g_eval][:, ~removed])

    def relabel(ids: list[np.ndarray], kind: str) -> tuple[list[np.ndarray], int]:
        for t, frame_ids in enumerate(ids):
            if len(np.unique(frame_ids)) != len(frame_ids):
                raise InputError(f"{where} {kind}: frame {t}: a track id repeats within the frame")
        unique = np.unique(np.concatenate(ids)) if ids else np.zeros(0, dtype=np.int64)
        return [np.searchsorted(unique, i) for i in ids], len(unique)

    gt_ids, n_gt_ids = relabel(gt_ids, "labels")
    tr_ids, n_tr_ids = relabel(tr_ids, "results")
    return Sequence2D(
        gt_ids=gt_ids,
        tracker_ids=tr_ids,
        similarity=sims,
        num_gt_ids=n_gt_ids,
        num_tracker_ids=n_tr_ids,
        num_gt_dets=int(sum(len(i) for i in gt_ids)),
        num_tracker_dets=int(sum(len(i) for i in tr_ids)),
    )


def hota_counts(seq: Sequence2D) -> dict[str, np.ndarray]:
    """Per-alpha HOTA counts of one sequence: TP, FN, FP, LocA_sum, AssA/AssRe/AssPr sums."""
    from scipy.optimize import linear_sum_assignment

    n_a = len(ALPHAS)
    out = {k: np.zeros(n_a) for k in ("TP", "FN", "FP", "LocA_sum", "AssA", "AssRe", "AssPr")}
    if seq.num_tracker_dets == 0 or seq.num_gt_dets == 0:
        out["FN"][:] = seq.num_gt_dets
        out["FP"][:] = seq.num_tracker_dets
        return out
    potential = np.zeros((seq.num_gt_ids, seq.num_tracker_ids))
    gt_count = np.zeros((seq.num_gt_ids, 1))
    tr_count = np.zeros((1, seq.num_tracker_ids))
    for g, k, sim in zip(seq.gt_ids, seq.tracker_ids, seq.similarity, strict=True):
        denom = sim.sum(0)[None, :] + sim.sum(1)[:, None] - sim
        sim_iou = np.zeros_like(sim)
        mask = denom > _EPS
        sim_iou[mask] = sim[mask] / denom[mask]
        potential[g[:, None], k[None, :]] += sim_iou
        gt_count[g] += 1
        tr_count[0, k] += 1
    global_score = potential / (gt_count + tr_count - potential)
    matches = np.zeros((n_a, seq.num_gt_ids, seq.num_tracker_ids))
    for g, k, sim in zip(seq.gt_ids, seq.tracker_ids, seq.similarity, strict=True):
        if len(g) == 0 or len(k) == 0:
            out["FN"] += len(g)
            out["FP"] += len(k)
            continue
        rows, cols = linear_sum_assignment(-(global_score[g[:, None], k[None, :]] * sim))
        pair_sim = sim[rows, cols]
        ok = pair_sim[None, :] >= ALPHAS[:, None] - _EPS  # (A, P)
        n_match = ok.sum(1)
        out["TP"] += n_match
        out["FN"] += len(g) - n_match
        out["FP"] += len(k) - n_match
        out["LocA_sum"] += (ok * pair_sim[None, :]).sum(1)
        a_idx, p_idx = np.nonzero(ok)
        np.add.at(matches, (a_idx, g[rows[p_idx]], k[cols[p_idx]]), 1)
    ass_a = matches / np.maximum(1, gt_count + tr_count - matches)
    ass_re = matches / np.maximum(1, gt_count)
    ass_pr = matches / np.maximum(1, tr_count)
    tp = np.maximum(1, out["TP"])
    out["AssA"] = (matches * ass_a).sum((1, 2)) / tp
    out["AssRe"] = (matches * ass_re).sum((1, 2)) / tp
    out["AssPr"] = (matches * ass_pr).sum((1, 2)) / tp
    return out


def clear_counts(seq: Sequence2D, threshold: float = 0.5) -> dict[str, float]:
    """CLEAR counts of one sequence: TP, FN, FP, IDSW, Frag, MT, PT, ML, MOTP_sum."""
    from scipy.optimize import linear_sum_assignment

    out = dict.fromkeys(("TP", "FN", "FP", "IDSW", "Frag", "MT", "PT", "ML", "MOTP_sum"), 0.0)
    if seq.num_tracker_dets == 0 or seq.num_gt_dets == 0:
        out["FN"] = seq.num_gt_dets
        out["FP"] = seq.num_tracker_dets
        out["ML"] = seq.num_gt_ids if seq.num_tracker_dets == 0 else 0
        return out
    n = seq.num_gt_ids
    gt_count, gt_matched, frag = np.zeros(n), np.zeros(n), np.zeros(n)
    prev_id = np.full(n, np.nan)  # last matched tracker id, any time before
    prev_step = np.full(n, np.nan)  # matched tracker id in the previous frame
    for g, k, sim in zip(seq.gt_ids, seq.tracker_ids, seq.similarity, strict=True):
        if len(g) == 0:
            out["FP"] += len(k)
            continue
        if len(k) == 0:
            out["FN"] += len(g)
            gt_count[g] += 1
            continue
        score = 1000.0 * (k[None, :] == prev_step[g][:, None]) + sim
        score[sim < threshold - _EPS] = 0.0
        rows, cols = linear_sum_assignment(-score)
        ok = score[rows, cols] > _EPS
        rows, cols = rows[ok], cols[ok]
        mg, mk = g[rows], k[cols]
        before = prev_id[mg]
        out["IDSW"] += float(np.sum(~np.isnan(before) & (mk != before)))
        gt_count[g] += 1
        gt_matched[mg] += 1
        not_tracked_before = np.isnan(prev_step)
        prev_id[mg] = mk
        prev_step[:] = np.nan
        prev_step[mg] = mk
        frag += not_tracked_before & ~np.isnan(prev_step)
        out["TP"] += len(mg)
        out["FN"] += len(g) - len(mg)
        out["FP"] += len(k) - len(mg)
        out["MOTP_sum"] += float(sim[rows, cols].sum())
    ratio = gt_matched[gt_count > 0] / gt_count[gt_count > 0]
    out["MT"] = float(np.sum(ratio > 0.8))
    out["PT"] = float(np.sum(ratio >= 0.2)) - out["MT"]
    out["ML"] = n - out["MT"] - out["PT"]
    out["Frag"] = float(np.sum(frag[frag > 0] - 1))
    return out


def identity_counts(seq: Sequence2D, threshold: float = 0.5) -> dict[str, float]:
    """Identity counts of one sequence: IDTP, IDFN, IDFP (global one-to-one id matching)."""
    from scipy.optimize import linear_sum_assignment

    if seq.num_tracker_dets == 0 or seq.num_gt_dets == 0:
        return {"IDTP": 0.0, "IDFN": float(seq.num_gt_dets), "IDFP": float(seq.num_tracker_dets)}
    ng, nt = seq.num_gt_ids, seq.num_tracker_ids
    potential = np.zeros((ng, nt))
    gt_count, tr_count = np.zeros(ng), np.zeros(nt)
    for g, k, sim in zip(seq.gt_ids, seq.tracker_ids, seq.similarity, strict=True):
        r, c = np.nonzero(sim >= threshold)
        np.add.at(potential, (g[r], k[c]), 1)
        gt_count[g] += 1
        tr_count[k] += 1
    fp = np.zeros((ng + nt, ng + nt))
    fn = np.zeros((ng + nt, ng + nt))
    fp[ng:, :nt] = 1e10
    fn[:ng, nt:] = 1e10
    fn[:ng, :nt] = gt_count[:, None]
    fn[np.arange(ng), nt + np.arange(ng)] = gt_count
    fp[:ng, :nt] = tr_count[None, :]
    fp[ng + np.arange(nt), np.arange(nt)] = tr_count
    fn[:ng, :nt] -= potential
    fp[:ng, :nt] -= potential
    rows, cols = linear_sum_assignment(fn + fp)
    idfn = float(fn[rows, cols].sum().astype(int))
    idfp = float(fp[rows, cols].sum().astype(int))
    return {"IDTP": float(gt_count.sum() - idfn), "IDFN": idfn, "IDFP": idfp}


def combine(per_sequence: list[tuple[dict, dict, dict]]) -> dict[str, float]:
    """Sum the per-sequence counts and compute the final figures (fractions; counts as ints)."""
    hota = [h for h, _, _ in per_sequence]
    tp = sum(h["TP"] for h in hota) if hota else np.zeros(len(ALPHAS))
    fn = sum(h["FN"] for h in hota) if hota else np.zeros(len(ALPHAS))
    fp = sum(h["FP"] for h in hota) if hota else np.zeros(len(ALPHAS))
    weight = np.maximum(1.0, tp)
    ass = {k: sum(h[k] * h["TP"] for h in hota) / weight for k in ("AssA", "AssRe", "AssPr")}
    loc_sum = sum(
        np.maximum(1e-10, h["LocA_sum"]) / np.maximum(1e-10, h["TP"]) * h["TP"] for h in hota
    )
    loc = np.maximum(1e-10, loc_sum) / np.maximum(1e-10, tp)
    det_a = tp / np.maximum(1, tp + fn + fp)
    det_re = tp / np.maximum(1, tp + fn)
    det_pr = tp / np.maximum(1, tp + fp)
    res: dict[str, float] = {
        "HOTA": float(np.mean(np.sqrt(det_a * ass["AssA"]))),
        "DetA": float(np.mean(det_a)),
        "AssA": float(np.mean(ass["AssA"])),
        "DetRe": float(np.mean(det_re)),
        "DetPr": float(np.mean(det_pr)),
        "AssRe": float(np.mean(ass["AssRe"])),
        "AssPr": float(np.mean(ass["AssPr"])),
        "LocA": float(np.mean(loc)),
    }
    c = (
        {k: sum(cl[k] for _, cl, _ in per_sequence) for k in per_sequence[0][1]}
        if per_sequence
        else {}
    )
    n_gt = max(1.0, c.get("TP", 0) + c.get("FN", 0))
    res["MOTA"] = (c.get("TP", 0) - c.get("FP", 0) - c.get("IDSW", 0)) / n_gt
    res["MOTP"] = c.get("MOTP_sum", 0) / max(1.0, c.get("TP", 0))
    for key, name in (("TP", "CLR_TP"), ("FN", "CLR_FN"), ("FP", "CLR_FP"), ("IDSW", "IDSW")):
        res[name] = int(c.get(key, 0))
    for key in ("Frag", "MT", "PT", "ML"):
        res[key] = int(c.get(key, 0))
    i = {k: sum(ident[k] for _, _, ident in per_sequence) for k in ("IDTP", "IDFN", "IDFP")}
    res["IDF1"] = i["IDTP"] / max(1.0, i["IDTP"] + 0.5 * i["IDFP"] + 0.5 * i["IDFN"])
    res.update({k: int(v) for k, v in i.items()})
    return res


def evaluate_sequences(
    labels: dict[str, KittiObjects],
    results: dict[str, KittiObjects],
    seqmap: list[tuple[str, int]],
    cls: str,
) -> dict[str, float]:
    """HOTA / CLEAR / identity figures of class ``cls`` over the sequences of ``seqmap``."""
    per_seq = []
    for seq, n_frames in seqmap:
        data = preprocess_sequence(
            labels[seq], results[seq], n_frames, cls, where=f"sequence {seq}"
        )
        per_seq.append((hota_counts(data), clear_counts(data), identity_counts(data)))
    return combine(per_seq)


def evaluate_hota(
    labels_dir: str | os.PathLike[str],
    results_dir: str | os.PathLike[str],
    seqmap_path: str | os.PathLike[str],
    classes: tuple[str, ...] = ("car", "pedestrian"),
) -> dict[str, dict[str, float]]:
    """Evaluate ``results_dir/<seq>.txt`` against ``labels_dir/<seq>.txt`` -> {class: figures}.

    Every sequence of the seqmap must have a result file (it may be empty).
    """
    seqmap = read_seqmap(seqmap_path)
    labels, results = load_pairs(labels_dir, results_dir, seqmap)
    return {cls: evaluate_sequences(labels, results, seqmap, cls) for cls in classes}


def load_pairs(
    labels_dir: str | os.PathLike[str],
    results_dir: str | os.PathLike[str],
    seqmap: list[tuple[str, int]],
) -> tuple[dict[str, KittiObjects], dict[str, KittiObjects]]:
    """Read the label and result file of every sequence (InputError naming a missing one)."""
    labels, results = {}, {}
    for seq, _ in seqmap:
        for folder, store, kind, reader in (
            (labels_dir, labels, "label", read_labels),
            (results_dir, results, "result", read_results),
        ):
            path = Path(folder) / f"{seq}.txt"
            if not path.is_file():
                raise InputError(f"{path}: {kind} file of sequence {seq} is missing")
            store[seq] = reader(path)
    return labels, results
