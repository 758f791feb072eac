"""Tracker-like submissions made by perturbing a dataroot's ground-truth tracks (for evaluator
tests and benchmarks): dropped boxes (gaps), fresh ids and id swaps, jitter (some of it beyond
the 2 m gate), untouched tracks (zero distance), false positives, near duplicates, wrong classes,
empty samples and per-track and per-box score variation. Deterministic in ``seed``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.datasets.nuscenes.annotations import TRACKING_CATEGORIES
from easypoly.datasets.nuscenes.submission import DEFAULT_META
from easypoly.io_utils import atomic_write_json


@dataclass(frozen=True)
class Perturbation:
    """Rates of each perturbation (probabilities per box unless stated).

    ``drop``: box removed; ``new_id``: the track takes a fresh id from this box on; ``swap``: the
    track swaps ids with another track of the sample from this box on; ``jitter`` (m): std of the
    xy noise of a jittered track; ``exact_tracks``: fraction of tracks left exact; ``far``: the
    box jumps 2-4 m; ``false_positives``: mean number per sample; ``duplicate``: a second box
    near the first with its own id; ``wrong_class``: the box gets another class;
    ``empty_sample``: probability that a sample has no box at all; ``score_noise``: std of the
    per-box score noise around the track's score; ``invisible``: keep the boxes of annotations
    without lidar or radar points (which the evaluation removes from the ground truth).
    """

    drop: float = 0.1
    new_id: float = 0.02
    swap: float = 0.02
    jitter: float = 0.4
    exact_tracks: float = 0.2
    far: float = 0.02
    false_positives: float = 1.5
    duplicate: float = 0.05
    wrong_class: float = 0.02
    empty_sample: float = 0.05
    score_noise: float = 0.1
    invisible: bool = True


#: No perturbation at all: every ground-truth box of a tracking class, one id per instance.
PERFECT = Perturbation(
    drop=0.0,
    new_id=0.0,
    swap=0.0,
    jitter=0.0,
    exact_tracks=1.0,
    far=0.0,
    false_positives=0.0,
    duplicate=0.0,
    wrong_class=0.0,
    empty_sample=0.0,
    score_noise=0.0,
)


def _box(token, xyz, ann, tid, name, score) -> dict:
    return {
        "sample_token": token,
        "translation": [float(v) for v in xyz],
        "size": ann["size"],
        "rotation": ann["rotation"],
        "velocity": [0.0, 0.0],
        "tracking_id": tid,
        "tracking_name": name,
        "tracking_score": float(score),
    }


def perturbed_submission(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    *,
    seed: int = 0,
    perturbation: Perturbation = Perturbation(),
) -> dict:
    """A submission ``{"meta": ..., "results": {sample token: [box, ...]}}`` covering every sample
    of ``split``, built from the ground-truth tracks with ``perturbation``."""
    from easypoly.datasets.nuscenes.tables import load_split, load_table

    p = perturbation
    rng = np.random.default_rng(seed)
    info = load_split(dataroot, version, split)
    categories = {r["token"]: r["name"] for r in load_table(dataroot, version, "category")}
    inst_class = {
        r["token"]: TRACKING_CATEGORIES.get(categories.get(r["category_token"], ""))
        for r in load_table(dataroot, version, "instance")
    }
    wanted = set(info.sample_tokens)
    anns: dict[str, list[dict]] = {}
    for r in load_table(dataroot, version, "sample_annotation"):
        if r["sample_token"] in wanted and inst_class.get(r["instance_token"]):
            anns.setdefault(r["sample_token"], []).append(r)
    names = list(NUSCENES_TRACKING_CLASSES)
    results: dict[str, list[dict]] = {}
    serial = 0
    for scene in info.scenes:
        ids: dict[str, str] = {}
        base_score: dict[str, float] = {}
        exact: dict[str, bool] = {}
        for token in scene.sample_tokens:
            boxes: list[dict] = []
            frame_anns = anns.get(token, [])
            for ann in frame_anns:  # ids first, so that a swap never duplicates an id
                inst = ann["instance_token"]
                if inst not in ids:
                    ids[inst] = f"{scene.name}-{serial}"
                    serial += 1
                    base_score[inst] = float(rng.uniform(0.2, 1.0))
                    exact[inst] = bool(rng.random() < p.exact_tracks)
                if rng.random() < p.new_id:
                    ids[inst] = f"{scene.name}-{serial}"
                    serial += 1
            for ann in frame_anns:
                inst = ann["instance_token"]
                if rng.random() < p.swap and len(frame_anns) > 1:
                    other = frame_anns[int(rng.integers(len(frame_anns)))]["instance_token"]
                    ids[inst], ids[other] = ids[other], ids[inst]
            for ann in frame_anns:
                inst = ann["instance_token"]
                if rng.random() < p.drop:
                    continue
                if not p.invisible and ann["num_lidar_pts"] + ann["num_radar_pts"] == 0:
                    continue
                xyz = np.array(ann["translation"], dtype=np.float64)
                if not exact[inst]:
                    xyz[:2] += rng.normal(0.0, p.jitter, 2)
                if rng.random() < p.far:
                    angle = rng.uniform(0, 2 * np.pi)
                    xyz[:2] += rng.uniform(2.0, 4.0) * np.array([np.cos(angle), np.sin(angle)])
                name = inst_class[inst]
                if rng.random() < p.wrong_class:
                    name = names[int(rng.integers(len(names)))]
                score = np.clip(base_score[inst] + rng.normal(0.0, p.score_noise), 0.01, 1.0)
                boxes.append(_box(token, xyz, ann, ids[inst], name, score))
                if rng.random() < p.duplicate:
                    near = xyz.copy()
                    near[:2] += rng.normal(0.0, 0.8, 2)
                    boxes.append(
                        _box(token, near, ann, f"dup-{serial}", name, rng.uniform(0.01, 0.6))
                    )
                    serial += 1
            n_fp = int(rng.poisson(p.false_positives)) if frame_anns else 0
            for _ in range(n_fp):
                ann = frame_anns[int(rng.integers(len(frame_anns)))]
                xyz = np.array(ann["translation"], dtype=np.float64)
                xyz[:2] += rng.uniform(-25, 25, 2)
                name = names[int(rng.integers(len(names)))]
                boxes.append(_box(token, xyz, ann, f"fp-{serial}", name, rng.uniform(0.01, 0.5)))
                serial += 1
            results[token] = [] if rng.random() < p.empty_sample else boxes
    return {"meta": dict(DEFAULT_META), "results": results}


def write_perturbed_submission(
    path: str | os.PathLike[str],
    dataroot: str | os.PathLike[str],
    version: str,
    split: str,
    *,
    seed: int = 0,
    perturbation: Perturbation = Perturbation(),
) -> None:
    """Write :func:`perturbed_submission` to ``path`` (JSON)."""
    atomic_write_json(
        path,
        perturbed_submission(dataroot, version, split, seed=seed, perturbation=perturbation),
    )
