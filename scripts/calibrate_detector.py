"""Calibrate the synthetic detector's ``kitti`` profile on real KITTI PointRCNN detections.

Usage::

    python scripts/calibrate_detector.py [--kitti ../shared/data/kitti] [--split train]
        [--out src/easypoly/sim/detector_kitti.json]

What is measured (per class Car, Pedestrian, Cyclist; KITTI tracking labels ``label_02`` against
the PointRCNN boxes in ``detections/pointrcnn``; everything in the rectified camera frame, where
the bird's-eye plane is (x, z) and the range of a box is the BEV distance of its centre from the
camera):

* **Matching.** Per frame and class, Hungarian assignment on BEV centre distance with a gate
  (car 2.0 m, pedestrian 1.0 m, cyclist 1.5 m). Ground truth of the class is every labelled box of
  that type; boxes of ignored look-alike types (car: Van, Truck, Tram, Misc; pedestrian:
  Person_sitting) may absorb detections but are never counted as misses.
* **Recall vs range** in 10 m bins, on unoccluded and partly occluded ground truth (KITTI
  ``occluded`` 0-1), and the recall of ``occluded`` = 1 and 2 relative to 0 in the same range bins
  (``recall_occlusion_factor``).
* **Error spreads** of matched pairs, as a robust sigma (1.4826 · MAD) per range bin, fitted by
  weighted least squares with ``sigma(r) = a + b·r``: position along the object's heading
  (``pos_sigma_long``), across it (``pos_sigma_lat``), vertical (``pos_sigma_z``, geometric
  centres), yaw (after folding 180° flips) and log size ratios (one line for w, l, h together,
  plus the mean log ratio per dimension as ``size_log_bias``).
* **Yaw flips**: fraction of matches whose yaw error exceeds 90°.
* **Scores.** PointRCNN writes raw logits (about -0.9 to 15.7), not probabilities; the profile
  stays in logit space and the simulator emits ``sigmoid(logit)``. True positives:
  ``logit = a + b·r + N(0, sd)`` (least squares), with ``tp_logit_track_share`` the share of the
  residual variance that is constant along a ground-truth track (between-track variance over
  total). False positives and duplicates: mean and sd of their logits. ``score_logit_min`` is the
  lowest logit in the file (the detector's own output threshold).
* **Score vs localisation error** (``score_error_slope``). With ``z`` the true positive's logit
  residual (above) divided by its sd, and ``u`` an error normalised by its range table
  (position: along and across together; yaw: flips excluded; size: the three log ratios less
  their median), the least-squares slope ``c`` of ``log|u|`` on ``z``: the error's scale is
  about ``exp(c·z)`` (``c < 0``: higher-scored boxes are better localised). Measured on the train
  split: car position -0.27, yaw -0.32, size -0.12; cyclist -0.10 / -0.17 / -0.17; pedestrian
  -0.02 / -0.07 / -0.19.
* **Duplicates**: detections left unmatched within 1.5 gates of a matched ground truth of the
  same class, per true positive (``dup_rate``), their offset from the ground truth
  (``dup_offset_sigma``, m) and their logit minus their twin's logit (``dup_logit_drop``).
* **Clutter**: the remaining unmatched detections that are not on an ignored box and not mostly
  (> 50 % of their 2D box) inside a DontCare region, per frame (``fp_per_frame``), their range
  histogram, the share lying within 4 m of a labelled box of any type (``fp_near_object``), and
  how often one has a same-class clutter box within one gate in the previous frame
  (``fp_persistence_10hz``; ego motion is not compensated, so this is a lower bound; the 2 Hz
  ``fp_persistence`` is its fifth power).
* **Persistence over time** (nuScenes key frames are 0.5 s apart, KITTI frames 0.1 s, so the lags
  used for the 2 Hz profile are 5 KITTI frames): P(miss at t+5 | miss at t) for ground truth seen in
  both frames (``miss_persistence``), the same at lag 1, and the correlation of the range-normalised
  position error between t and t+5 for boxes matched in both (``error_autocorr``).
* **Confusion**: fraction of Truck ground truth matched by a Car detection, and fraction of
  Pedestrian / Cyclist ground truth matched only by the other class's detection.

PointRCNN outputs no velocity; the profile's velocity noise is not measured (documented in the
file). The script writes the ``kitti`` profile read by :mod:`easypoly.sim`.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

REPO = Path(__file__).resolve().parents[1]
DEFAULT_KITTI = REPO / ".." / "shared" / "data" / "kitti"
DEFAULT_OUT = REPO / "src" / "easypoly" / "sim" / "detector_kitti.json"

CLASSES = {"car": "Car", "pedestrian": "Pedestrian", "cyclist": "Cyclist"}
DET_TYPE = {"1": "pedestrian", "2": "car", "3": "cyclist"}
IGNORED_TYPES = {
    "car": ("Van", "Truck", "Tram", "Misc"),
    "pedestrian": ("Person", "Person_sitting"),
}
GATE = {"car": 2.0, "pedestrian": 1.0, "cyclist": 1.5}
RANGE_BINS = np.array([0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 80.0])
NEAR_OBJECT = 4.0  # m: clutter this close to a labelled box counts as "near an object"
LAG = 5  # KITTI frames per nuScenes key-frame interval (0.5 s at 10 Hz)


def read_seqmap(path: Path) -> list[str]:
    """Sequence names listed in a KITTI ``.seqmap`` file."""
    return [line.split()[0] for line in path.read_text().splitlines() if line.strip()]


def read_labels(path: Path) -> dict[str, np.ndarray]:
    """KITTI tracking labels as column arrays (frame, track, type, occluded, box, 3D box)."""
    rows = [line.split() for line in path.read_text().splitlines() if line.strip()]
    cols = list(zip(*rows, strict=True)) if rows else [()] * 17
    f = lambda i: np.asarray(cols[i], dtype=np.float64)  # noqa: E731
    return {
        "frame": f(0).astype(np.int64),
        "track": f(1).astype(np.int64),
        "type": np.asarray(cols[2], dtype=object),
        "occluded": f(4).astype(np.int64),
        "box2d": np.stack([f(6), f(7), f(8), f(9)], axis=1),
        "hwl": np.stack([f(10), f(11), f(12)], axis=1),
        "xyz": np.stack([f(13), f(14), f(15)], axis=1),
        "ry": f(16),
    }


def read_detections(root: Path, seq: str) -> dict[str, np.ndarray]:
    """PointRCNN detections of one sequence, all three classes."""
    rows = []
    for name in ("Car", "Pedestrian", "Cyclist"):
        path = root / "detections" / "pointrcnn" / name / f"{seq}.txt"
        if path.exists():
            rows += [line.split(",") for line in path.read_text().splitlines() if line.strip()]
    a = np.asarray(rows, dtype=object).reshape(-1, 15)
    num = a[:, [0, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13]].astype(np.float64)
    return {
        "frame": num[:, 0].astype(np.int64),
        "cls": np.asarray([DET_TYPE[t] for t in a[:, 1]], dtype=object),
        "box2d": num[:, 1:5],
        "score": num[:, 5],
        "hwl": num[:, 6:9],
        "xyz": num[:, 9:12],
        "ry": num[:, 12],
    }


def wrap(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def inside_fraction(box: np.ndarray, regions: np.ndarray) -> np.ndarray:
    """For (N,4) 2D boxes, the largest fraction of each box's area inside one of (M,4) regions."""
    if len(box) == 0 or len(regions) == 0:
        return np.zeros(len(box))
    x1 = np.maximum(box[:, None, 0], regions[None, :, 0])
    y1 = np.maximum(box[:, None, 1], regions[None, :, 1])
    x2 = np.minimum(box[:, None, 2], regions[None, :, 2])
    y2 = np.minimum(box[:, None, 3], regions[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = np.maximum((box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1]), 1e-9)
    return (inter / area[:, None]).max(axis=1)


def bev(xyz: np.ndarray) -> np.ndarray:
    """BEV (x, z) of camera-frame points."""
    return xyz[:, [0, 2]]


def robust_sigma(x: np.ndarray) -> float:
    """1.4826 × median absolute deviation from the median."""
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if len(x) else float("nan")


def fit_sigma_table(values: np.ndarray, rng: np.ndarray, min_count: int = 20) -> dict:
    """Robust sigma per range bin (bins with at least ``min_count`` values): the profile table."""
    centres, sigmas, counts = [], [], []
    for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:], strict=True):
        sel = (rng >= lo) & (rng < hi)
        if sel.sum() >= min_count:
            centres.append(round(float(np.mean(rng[sel])), 1))
            sigmas.append(round(max(robust_sigma(values[sel]), 0.002), 4))
            counts.append(int(sel.sum()))
    if not centres:
        centres, sigmas, counts = [0.0], [round(max(robust_sigma(values), 0.002), 4)], [len(values)]
    return {"range_m": centres, "value": sigmas, "n": counts}


def match_frame(
    gt_xy: np.ndarray, det_xy: np.ndarray, gate: float
) -> tuple[np.ndarray, np.ndarray]:
    """Hungarian matching on BEV centre distance, pairs beyond ``gate`` dropped."""
    if len(gt_xy) == 0 or len(det_xy) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    d = np.linalg.norm(gt_xy[:, None] - det_xy[None], axis=2)
    r, c = linear_sum_assignment(np.where(d <= gate, d, 1e6))
    keep = d[r, c] <= gate
    return r[keep], c[keep]


def calibrate(kitti: Path, seqs: list[str]) -> dict:
    """Measure the detector statistics described in the module docstring."""
    acc = {c: defaultdict(list) for c in CLASSES}
    frames_total = 0
    truck_total = truck_as_car = 0
    cross = {"pedestrian": [0, 0], "cyclist": [0, 0]}  # [gt missed by own class, matched by other]
    all_logits = []
    for seq in seqs:
        lab = read_labels(kitti / "label_02" / f"{seq}.txt")
        det = read_detections(kitti, seq)
        all_logits.append(det["score"])
        n_frames = int(max(lab["frame"].max(initial=0), det["frame"].max(initial=0))) + 1
        frames_total += n_frames
        lab_centre = lab["xyz"].copy()
        lab_centre[:, 1] -= lab["hwl"][:, 0] / 2
        det_centre = det["xyz"].copy()
        det_centre[:, 1] -= det["hwl"][:, 0] / 2
        lab_by_frame = defaultdict(list)
        for i, fr in enumerate(lab["frame"]):
            lab_by_frame[int(fr)].append(i)
        det_by_frame = defaultdict(list)
        for i, fr in enumerate(det["frame"]):
            det_by_frame[int(fr)].append(i)
        prev_clutter = {c: np.zeros((0, 2)) for c in CLASSES}
        for fr in range(n_frames):
            li = np.asarray(lab_by_frame.get(fr, []), dtype=np.int64)
            di = np.asarray(det_by_frame.get(fr, []), dtype=np.int64)
            dontcare = (
                lab["box2d"][li[lab["type"][li] == "DontCare"]] if len(li) else np.zeros((0, 4))
            )
            own_hit = {}
            for cls, ktype in CLASSES.items():
                a = acc[cls]
                g = li[lab["type"][li] == ktype] if len(li) else li
                d = di[det["cls"][di] == cls] if len(di) else di
                gxy, dxy = bev(lab_centre[g]), bev(det_centre[d])
                r, c = match_frame(gxy, dxy, GATE[cls])
                hit = np.zeros(len(g), dtype=bool)
                hit[r] = True
                own_hit[cls] = (g, hit)
                g_rng = np.linalg.norm(gxy, axis=1)
                a["gt_range"].append(g_rng)
                a["gt_occ"].append(lab["occluded"][g])
                a["gt_hit"].append(hit)
                a["gt_key"].append(
                    np.stack(
                        [np.full(len(g), int(seq)), lab["track"][g], np.full(len(g), fr)], axis=1
                    )
                )
                # Matched pairs: errors in the object's frame.
                gm, dm = g[r], d[c]
                delta = bev(det_centre[dm]) - bev(lab_centre[gm])
                ry = lab["ry"][gm]
                heading = np.stack([np.cos(ry), -np.sin(ry)], axis=1)
                normal = np.stack([np.sin(ry), np.cos(ry)], axis=1)
                a["e_long"].append(np.sum(delta * heading, axis=1))
                a["e_lat"].append(np.sum(delta * normal, axis=1))
                a["e_z"].append(det_centre[dm, 1] - lab_centre[gm, 1])
                a["e_size"].append(
                    np.log(det["hwl"][dm][:, [1, 2, 0]] / lab["hwl"][gm][:, [1, 2, 0]])
                )
                a["e_yaw"].append(wrap(det["ry"][dm] - ry))
                a["m_range"].append(g_rng[r])
                a["m_logit"].append(det["score"][dm])
                a["m_key"].append(
                    np.stack(
                        [np.full(len(gm), int(seq)), lab["track"][gm], np.full(len(gm), fr)], axis=1
                    )
                )
                # Unmatched detections: duplicates, ignored, clutter.
                un = np.setdiff1d(np.arange(len(d)), c)
                if len(un) == 0:
                    prev_clutter[cls] = np.zeros((0, 2))
                    continue
                uxy = dxy[un]
                dup = np.zeros(len(un), dtype=bool)
                if len(r):
                    dd = np.linalg.norm(uxy[:, None] - gxy[r][None], axis=2)
                    near = dd.min(axis=1) <= 1.5 * GATE[cls]
                    dup = near
                    twin = c[dd.argmin(axis=1)]
                    a["dup_offset"].append(dd.min(axis=1)[near])
                    a["dup_drop"].append(det["score"][d[twin[near]]] - det["score"][d[un[near]]])
                    a["dup_logit"].append(det["score"][d[un[near]]])
                a["n_dup"].append(int(dup.sum()))
                ign_types = IGNORED_TYPES.get(cls, ())
                ig = li[np.isin(lab["type"][li], ign_types)] if len(li) else li
                other = li[np.isin(lab["type"][li], [t for k, t in CLASSES.items() if k != cls])]
                on_ignored = np.zeros(len(un), dtype=bool)
                for pool in (ig, other):
                    if len(pool):
                        dd = np.linalg.norm(uxy[:, None] - bev(lab_centre[pool])[None], axis=2)
                        on_ignored |= dd.min(axis=1) <= GATE[cls]
                in_dc = inside_fraction(det["box2d"][d[un]], dontcare) > 0.5
                clutter = ~dup & ~on_ignored & ~in_dc
                cxy = uxy[clutter]
                a["fp_count"].append(int(clutter.sum()))
                a["fp_range"].append(np.linalg.norm(cxy, axis=1))
                a["fp_logit"].append(det["score"][d[un[clutter]]])
                solid = li[lab["type"][li] != "DontCare"]
                if len(cxy) and len(solid):
                    dd = np.linalg.norm(cxy[:, None] - bev(lab_centre[solid])[None], axis=2)
                    a["fp_near"].append(dd.min(axis=1) < NEAR_OBJECT)
                elif len(cxy):
                    a["fp_near"].append(np.zeros(len(cxy), dtype=bool))
                if len(cxy) and len(prev_clutter[cls]):
                    dd = np.linalg.norm(cxy[:, None] - prev_clutter[cls][None], axis=2)
                    a["fp_persist"].append(dd.min(axis=1) <= GATE[cls])
                elif len(cxy):
                    a["fp_persist"].append(np.zeros(len(cxy), dtype=bool))
                prev_clutter[cls] = cxy
            # Confusion: Truck ground truth matched by Car detections; ped <-> cyclist.
            if len(li):
                trucks = li[lab["type"][li] == "Truck"]
                cars = di[det["cls"][di] == "car"] if len(di) else di
                truck_total += len(trucks)
                rt, _ = match_frame(bev(lab_centre[trucks]), bev(det_centre[cars]), GATE["car"])
                truck_as_car += len(rt)
                for cls, other_cls in (("pedestrian", "cyclist"), ("cyclist", "pedestrian")):
                    g, hit = own_hit[cls]
                    od = di[det["cls"][di] == other_cls] if len(di) else di
                    missed = g[~hit]
                    ro, _ = match_frame(bev(lab_centre[missed]), bev(det_centre[od]), GATE[cls])
                    cross[cls][0] += int(len(g))
                    cross[cls][1] += int(len(ro))
    logits = np.concatenate(all_logits)
    out = {"frames": frames_total, "score_logit_min": round(float(logits.min()), 3), "classes": {}}
    for cls in CLASSES:
        a = {
            k: (np.concatenate(v) if isinstance(v[0], np.ndarray) else np.asarray(v))
            for k, v in acc[cls].items()
            if len(v)
        }
        out["classes"][cls] = summarise(cls, a, frames_total)
    out["classes"]["car"]["confusion"] = {"truck": 0.0}
    out["truck_as_car_rate"] = round(truck_as_car / max(truck_total, 1), 4)
    for cls, other_cls in (("pedestrian", "cyclist"), ("cyclist", "pedestrian")):
        rate = cross[cls][1] / max(cross[cls][0], 1)
        out["classes"][cls]["confusion"] = {other_cls: round(rate, 4)}
    return out


def lagged_pairs(keys: np.ndarray, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) with the same (sequence, track) and frame_j = frame_i + lag."""
    lookup = {tuple(k): i for i, k in enumerate(keys.tolist())}
    i_idx, j_idx = [], []
    for i, (s, t, f) in enumerate(keys.tolist()):
        j = lookup.get((s, t, f + lag))
        if j is not None:
            i_idx.append(i)
            j_idx.append(j)
    return np.asarray(i_idx, dtype=np.int64), np.asarray(j_idx, dtype=np.int64)


def score_error_slope(
    a: dict[str, np.ndarray],
    z: np.ndarray,
    long: dict,
    lat: dict,
    yaw_fit: dict,
    flip: np.ndarray,
    size: np.ndarray,
    size_fit: dict,
) -> dict[str, float]:
    """Slope of log|normalised error| on the standardised TP logit residual ``z`` (N,).

    Position uses the along and across errors over their range tables, yaw the flip-folded error
    of unflipped boxes over its table, size the log ratios less their median over its table
    (``long``, ``lat``, ``yaw_fit``, ``size_fit``: the range tables; ``flip`` (N,) bool).
    """
    rng = a["m_range"]
    scaled = {
        "position": (
            np.concatenate(
                [
                    a["e_long"] / np.interp(rng, long["range_m"], long["value"]),
                    a["e_lat"] / np.interp(rng, lat["range_m"], lat["value"]),
                ]
            ),
            np.concatenate([z, z]),
        ),
        "yaw": (
            a["e_yaw"][~flip] / np.interp(rng[~flip], yaw_fit["range_m"], yaw_fit["value"]),
            z[~flip],
        ),
        "size": (
            (
                (size - np.median(size, axis=0))
                / np.interp(rng, size_fit["range_m"], size_fit["value"])[:, None]
            ).reshape(-1),
            np.repeat(z, 3),
        ),
    }
    out = {}
    for key, (u, zz) in scaled.items():
        ok = np.abs(u) > 1e-6
        out[key] = round(float(np.polyfit(zz[ok], np.log(np.abs(u[ok])), 1)[0]), 4)
    return out


def summarise(cls: str, a: dict[str, np.ndarray], frames: int) -> dict:
    """Turn the per-class accumulators into the profile's fitted numbers."""
    rng, occ, hit = a["gt_range"], a["gt_occ"], a["gt_hit"]
    centres, recalls, counts = [], [], []
    factors = {1: [], 2: []}
    for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:], strict=True):
        sel = (rng >= lo) & (rng < hi)
        base = sel & (occ <= 1)
        if base.sum() >= 20:
            centres.append(round(float(np.mean(rng[base])), 1))
            recalls.append(round(float(hit[base].mean()), 4))
            counts.append(int(base.sum()))
        ref = sel & (occ == 0)
        for level in (1, 2):
            s = sel & (occ == level)
            if s.sum() >= 20 and ref.sum() >= 20 and hit[ref].mean() > 0:
                factors[level].append((hit[s].mean() / hit[ref].mean(), s.sum()))
    occ_factor = [1.0] + [
        round(min(1.0, float(np.average([f for f, _ in v], weights=[n for _, n in v]))), 4)
        if v
        else 1.0
        for v in (factors[1], factors[2])
    ]
    # Miss persistence at lag 1 and LAG (ground truth within 60 m).
    keys = a["gt_key"]
    miss = ~hit
    persist = {}
    for lag in (1, LAG):
        i, j = lagged_pairs(keys, lag)
        sel = miss[i] & (rng[i] < 60)
        persist[lag] = round(float(miss[j][sel].mean()), 4) if sel.any() else 0.0
    m_rng = a["m_range"]
    long = fit_sigma_table(a["e_long"], m_rng)
    lat = fit_sigma_table(a["e_lat"], m_rng)
    z = fit_sigma_table(a["e_z"], m_rng)
    yaw = a["e_yaw"]
    flip = np.abs(yaw) > np.pi / 2
    yaw_fold = wrap(yaw - np.pi * flip)
    yaw_fit = fit_sigma_table(yaw_fold[~flip], m_rng[~flip])
    size = a["e_size"]
    size_fit = fit_sigma_table((size - np.median(size, axis=0)).reshape(-1), np.repeat(m_rng, 3))
    # Error autocorrelation at lag LAG of the range-normalised position error.
    i, j = lagged_pairs(a["m_key"], LAG)
    rho = []
    for e, fit in ((a["e_long"], long), (a["e_lat"], lat)):
        u = e / np.interp(m_rng, fit["range_m"], fit["value"])
        ok = (np.abs(u[i]) < 5) & (np.abs(u[j]) < 5)
        rho.append(np.corrcoef(u[i][ok], u[j][ok])[0, 1])
    # True-positive logits: linear in range; share of the residual constant along a track.
    logit = a["m_logit"]
    b, a0 = np.polyfit(m_rng, logit, 1)
    resid = logit - (a0 + b * m_rng)
    track_ids = a["m_key"][:, 0] * 100000 + a["m_key"][:, 1]
    _, inv, cnt = np.unique(track_ids, return_inverse=True, return_counts=True)
    means = np.bincount(inv, weights=resid) / cnt
    share = float(np.var(means[inv]) / np.var(resid)) if np.var(resid) > 0 else 0.0
    slope = score_error_slope(a, resid / np.std(resid), long, lat, yaw_fit, flip, size, size_fit)
    fp_logit = a.get("fp_logit", np.zeros(0))
    fp_range = a.get("fp_range", np.zeros(0))
    hist, _ = np.histogram(fp_range, bins=RANGE_BINS)
    n_tp = int(hit.sum())
    dup_off = a.get("dup_offset", np.zeros(0))
    dup_drop = a.get("dup_drop", np.zeros(0))
    fp_persist = float(np.mean(a["fp_persist"])) if "fp_persist" in a else 0.0
    sigmoid = lambda x: 1 / (1 + np.exp(-x))  # noqa: E731
    return {
        "recall": {"range_m": centres, "value": recalls, "n": counts},
        "recall_occlusion_factor": occ_factor,
        "miss_persistence": persist[LAG],
        "miss_persistence_10hz": persist[1],
        "pos_sigma_long": long,
        "pos_sigma_lat": lat,
        "pos_sigma_z": z,
        "size_log_bias": [round(float(x), 4) for x in np.median(size, axis=0)],
        "size_log_sigma": size_fit,
        "yaw_sigma": yaw_fit,
        "yaw_flip_rate": round(float(flip.mean()), 4),
        "error_autocorr": round(float(np.nanmean(rho)), 4),
        "velocity_sigma": {"range_m": [0.0, 60.0], "value": [0.2, 0.45]},
        "tp_logit": [round(float(a0), 4), round(float(b), 5), round(float(np.std(resid)), 4)],
        "tp_logit_track_share": round(share, 4),
        "score_error_slope": slope,
        "dup_rate": round(len(dup_off) / max(n_tp, 1), 4),
        "dup_offset_sigma": round(float(np.sqrt(np.mean(dup_off**2))), 4) if len(dup_off) else 0.5,
        "dup_logit_drop": [round(float(np.mean(dup_drop)), 4), round(float(np.std(dup_drop)), 4)]
        if len(dup_drop) > 1
        else [2.0, 1.0],
        "fp_per_frame": round(len(fp_logit) / frames, 4),
        "fp_logit": [round(float(np.mean(fp_logit)), 4), round(float(np.std(fp_logit)), 4)],
        "fp_near_object": round(float(np.mean(a["fp_near"])), 4) if "fp_near" in a else 0.0,
        "fp_range_hist": {
            "edges_m": RANGE_BINS.tolist(),
            "weight": [round(float(x), 4) for x in hist / max(hist.sum(), 1)],
        },
        "fp_persistence": round(fp_persist**LAG, 4),
        "fp_persistence_10hz": round(fp_persist, 4),
        "measured": {
            "n_gt": int(len(hit)),
            "n_tp": n_tp,
            "recall_all": round(float(hit.mean()), 4),
            "n_fp": int(len(fp_logit)),
            "n_dup": int(len(dup_off)),
            "centre_error_median_m": round(float(np.median(np.hypot(a["e_long"], a["e_lat"]))), 4),
            "tp_prob_median": round(float(np.median(sigmoid(logit))), 4),
            "fp_prob_median": round(float(np.median(sigmoid(fp_logit))), 4)
            if len(fp_logit)
            else None,
        },
    }


def build_profile(stats: dict, split: str, seqs: list[str]) -> dict:
    """The ``kitti`` profile: measured classes plus the map from simulated classes to them."""
    classes = stats["classes"]
    classes["car"]["confusion"] = {"truck": 0.0}
    return {
        "name": "kitti",
        "description": (
            "Fitted on KITTI tracking PointRCNN detections vs label_02 by "
            "scripts/calibrate_detector.py (see its docstring for what was measured)."
        ),
        "source": {"split": split, "sequences": seqs, "frames": stats["frames"]},
        "score": "logit; the simulator emits sigmoid(logit)",
        "score_logit_min": stats["score_logit_min"],
        "truck_as_car_rate": stats["truck_as_car_rate"],
        "velocity_note": "PointRCNN has no velocity head: velocity_sigma is set, not measured",
        "class_map": {
            "car": "car",
            "truck": "car",
            "bus": "car",
            "trailer": "car",
            "pedestrian": "pedestrian",
            "bicycle": "cyclist",
            "motorcycle": "cyclist",
            "barrier": "car",
            "traffic_cone": "pedestrian",
        },
        "confusion": {
            "car": {"truck": 0.0},
            "truck": {"car": stats["truck_as_car_rate"]},
            "bicycle": {"motorcycle": classes["cyclist"]["confusion"]["pedestrian"]},
            "motorcycle": {"bicycle": classes["cyclist"]["confusion"]["pedestrian"]},
        },
        "classes": {
            k: {kk: vv for kk, vv in v.items() if kk != "confusion"}
            | {"cross_class_rate": v["confusion"]}
            for k, v in classes.items()
        },
    }


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--kitti", type=Path, default=DEFAULT_KITTI)
    parser.add_argument("--split", default="train", choices=["train", "val", "all"])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    seqmap = args.kitti / "splits" / f"{args.split}.seqmap"
    if not seqmap.exists():
        print(f"calibrate_detector: {seqmap} not found", file=sys.stderr)
        return 2
    seqs = read_seqmap(seqmap)
    stats = calibrate(args.kitti, seqs)
    profile = build_profile(stats, args.split, seqs)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(profile, indent=1) + "\n")
    for cls, c in profile["classes"].items():
        m = c["measured"]
        print(
            f"{cls:10s} recall {m['recall_all']:.3f} by range {c['recall']['value']} | "
            f"centre err median {m['centre_error_median_m']:.3f} m | "
            f"sigma long {c['pos_sigma_long']['value']} lat {c['pos_sigma_lat']['value']} | "
            f"yaw {c['yaw_sigma']['value']} flips {c['yaw_flip_rate']:.3f} | "
            f"FP/frame {c['fp_per_frame']:.3f} dup {c['dup_rate']:.3f} | "
            f"P(miss|miss) 0.1s {c['miss_persistence_10hz']:.2f} 0.5s {c['miss_persistence']:.2f}"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
