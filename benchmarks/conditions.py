"""The development conditions the presets are chosen and reported on, and a runner that tracks
and scores a configuration on one of them.

A condition is a nuScenes-format split with a detection file and the configuration changes the
data needs (none so far):

- ``kitti-clean``, ``kitti-hard``, ``kitti-model``: real KITTI trajectories converted by
  ``easypoly kitti to-nuscenes`` (2 Hz key frames, 20 s scenes, a world frame from ego poses
  estimated from the labels, detector-like velocities): PointRCNN's own detections, the same
  perturbed (localisation noise, misses, duplicates, clutter, score noise), and detections
  simulated from the ground truth by the built-in detector model; scored on the tracker boxes in
  the camera's view only (``easypoly kitti crop-view``: KITTI labels exist only there, so a
  coasting track beyond the view edge would count as a false positive that a 360-degree
  dataset does not have);
- ``synth``: the built-in synthetic world (``easypoly simulate``, default detector).

``part="train"`` gives the KITTI train sequences (``splits/train.seqmap``) and synthetic seed 10;
``part="val"`` the KITTI val sequences and synthetic seed 0. Tune on train only.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from easypoly.commands.track import scene_inputs
from easypoly.config import load_config
from easypoly.datasets.kitti.camera_view import crop_results
from easypoly.datasets.nuscenes import load_split, read_detections, write_submission
from easypoly.eval.nuscenes.fast import metrics_from_prepared
from easypoly.eval.nuscenes.fast_boxes import Prepared
from easypoly.eval.nuscenes.fast_data import prepare
from easypoly.pipeline.executors import run_scenes
from easypoly.pipeline.scene import assign_global_ids

KITTI_LEVELS = ("clean", "hard", "model")
#: synthetic world seed and scene count per part
SYNTH = {"train": (10, 30), "val": (0, 30)}


@dataclass(frozen=True)
class Condition:
    """One development condition: where its split and detections are, and the config changes
    (dotted overrides) its data needs."""

    name: str
    dataroot: Path
    version: str
    split: str
    detections: Path
    overrides: dict = field(default_factory=dict)
    #: score only the tracker boxes in the KITTI camera's view (datasets.kitti.camera_view)
    camera_view: bool = False


def kitti_conditions(
    data: Path,
    cache: Path,
    part: str,
    levels: tuple[str, ...] = KITTI_LEVELS,
    seed: int = 0,
    phase: int = 0,
) -> list[Condition]:
    """The KITTI-derived conditions of ``part`` ("train" / "val"), converted into ``cache`` once
    (key frames from KITTI frame ``phase`` of each sequence: 0 to 4)."""
    from easypoly.datasets.kitti.nuscenes_export import VERSION, export_benchmark

    out = cache / (f"kitti-{part}" if phase == 0 else f"kitti-{part}-phase-{phase}")
    split = f"kitti_{part}"
    missing = [lv for lv in levels if not (out / f"detections_{lv}.json").is_file()]
    if missing or not (out / VERSION / "sample.json").is_file():
        export_benchmark(
            data / "label_02",
            data / "splits" / f"{part}.seqmap",
            out,
            detections_dir=data / "detections" / "pointrcnn",
            levels=tuple(levels),
            seed=seed,
            split=split,
            phase=phase,
        )
    return [
        Condition(
            f"kitti-{lv}",
            out,
            VERSION,
            split,
            out / f"detections_{lv}.json",
            camera_view=True,
        )
        for lv in levels
    ]


#: synthetic variants for checks of robustness (never tuned on; only built when named):
#: name -> (detector profile, agent density)
SYNTH_VARIANTS = {"synth-kitti": ("kitti", 1.0), "synth-dense": ("centerpoint", 2.0)}


def synth_condition(cache: Path, part: str, name: str = "synth") -> Condition:
    """The synthetic world of ``part`` (or its variant ``name`` of :data:`SYNTH_VARIANTS`: another
    detector profile, a denser city), simulated into ``cache`` once."""
    from easypoly.sim import DEFAULT_SPLIT, DEFAULT_VERSION, simulate_world

    seed, scenes = SYNTH[part]
    detector, density = SYNTH_VARIANTS.get(name, ("centerpoint", 1.0))
    out = cache / (f"synth-{part}" if name == "synth" else f"{name}-{part}")
    if not (out / "detections.json").is_file():
        simulate_world(out, scenes=scenes, seed=seed, detector=detector, density=density)
    return Condition(name, out, DEFAULT_VERSION, DEFAULT_SPLIT, out / "detections.json")


def conditions(
    data: Path | None, cache: Path, part: str, names: tuple[str, ...] | None = None
) -> list[Condition]:
    """Every condition of ``part`` (KITTI ones only where ``data`` is given), or ``names``
    (which may also name the :data:`SYNTH_VARIANTS`)."""
    out = [synth_condition(cache, part)]
    if data is not None:
        out = kitti_conditions(data, cache, part) + out
    out += [synth_condition(cache, part, n) for n in SYNTH_VARIANTS if names and n in names]
    return [c for c in out if names is None or c.name in names]


#: synthetic world seeds of :func:`wide_conditions` per part (the first is :data:`SYNTH`'s)
WIDE_SYNTH_SEEDS = {"train": (10, 11, 12), "val": (0, 1, 2)}


def wide_conditions(
    data: Path,
    cache: Path,
    part: str,
    seeds: tuple[int, ...] = (0, 1, 2),
    phases: tuple[int, ...] = (0,),
) -> list[Condition]:
    """More draws of the same conditions, for decisions a single draw cannot carry: the clean
    level, the hard and model levels with each detection-noise ``seeds`` (named
    ``kitti-hard@1`` ...), and a synthetic world per :data:`WIDE_SYNTH_SEEDS` seed (``synth@11``
    ...). The first seed of each is the condition :func:`conditions` gives. Each further key
    frame phase of ``phases`` (1 to 4) adds the three KITTI levels with key frames from that
    KITTI frame on (named ``kitti-clean~2`` ...): other PointRCNN detections and other frames
    of the same trajectories, at the same 2 Hz."""
    from dataclasses import replace

    out = []
    for phase in (p for p in phases if p != 0):
        for c in kitti_conditions(data, cache, part, phase=phase):
            out.append(replace(c, name=f"{c.name}~{phase}"))
    for k, seed in enumerate(seeds):
        levels = KITTI_LEVELS if k == 0 else tuple(lv for lv in KITTI_LEVELS if lv != "clean")
        where = cache if k == 0 else cache / f"seed-{seed}"
        for c in kitti_conditions(data, where, part, levels, seed):
            out.append(c if k == 0 else replace(c, name=f"{c.name}@{seed}"))
    _, scenes = SYNTH[part]
    for k, seed in enumerate(WIDE_SYNTH_SEEDS[part]):
        if k == 0:
            out.append(synth_condition(cache, part))
            continue
        world = cache / f"synth-{part}-seed-{seed}"
        if not (world / "detections.json").is_file():
            from easypoly.sim import simulate_world

            simulate_world(world, scenes=scenes, seed=seed)
        first = out[-1]
        out.append(replace(first, name=f"synth@{seed}", dataroot=world,
                           detections=world / "detections.json"))  # fmt: skip
    return out


#: ground-truth boxes from which a class counts fully in a condition's gain (the KITTI train
#: sequences hold only ~100 cyclist and ~300 pedestrian boxes at 2 Hz)
GT_FULL_WEIGHT = 1000


def class_gains(labels: dict, ref: dict) -> tuple[float, dict[str, float]]:
    """The AMOTA gains of the per-class metrics ``labels`` over ``ref`` (``label_metrics`` of a
    summary): their mean weighted by ``min(1, ground-truth boxes / GT_FULL_WEIGHT)``, and
    ``{class: gain}``, for the classes with ground truth (AMOTA units, not points)."""
    classes = [c for c, v in ref["amota"].items() if np.isfinite(v)]
    w = np.array([min(1.0, ref["gt"][c] / GT_FULL_WEIGHT) for c in classes])
    g = np.array([labels["amota"][c] - ref["amota"][c] for c in classes])
    return float((w * g).sum() / w.sum()), dict(zip(classes, g.tolist(), strict=True))


def print_comparison(title: str, reference: str, rows: dict) -> None:
    """A markdown table of ``rows`` ({name: {amota, diff, diff_ci, mota, ids, fp, fn}}), the
    difference and its interval against ``reference`` in AMOTA points."""
    print(f"| {title} | AMOTA | vs {reference} (95 % CI) | MOTA | IDS | FP | FN |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        lo, hi = r["diff_ci"]
        print(
            f"| {name} | {r['amota']:.3f} | {100 * r['diff']:+.2f} "
            f"[{100 * lo:+.2f}, {100 * hi:+.2f}] | {r['mota']:.3f} | {r['ids']:.0f} "
            f"| {r['fp']:.0f} | {r['fn']:.0f} |"
        )
    print()


class Runner:
    """Tracks a configuration on one condition and scores it with the fast evaluator; the
    split and detections are read once."""

    def __init__(self, condition: Condition) -> None:
        self.condition = condition
        self.split = load_split(condition.dataroot, condition.version, condition.split)
        self.scenes = scene_inputs(self.split, read_detections(condition.detections, self.split))
        self._tmp = tempfile.TemporaryDirectory(prefix=f"easypoly-{condition.name}-")

    def prepared(self, preset: str, overrides: dict | None = None) -> Prepared:
        """Track with ``preset`` + the condition's and the given overrides; the evaluator's
        prepared boxes (for :func:`easypoly.eval.bootstrap.paired_bootstrap`)."""
        c = self.condition
        config = load_config(preset, {**c.overrides, **(overrides or {})})
        results = run_scenes(config, self.scenes, engine="serial")
        if c.camera_view:
            results = crop_results(results, self.split)
        tracks = assign_global_ids(results)
        path = Path(self._tmp.name) / "tracks.json"
        write_submission(path, self.split, tracks)
        return prepare(c.dataroot, c.version, c.split, path)

    def summary(self, preset: str, overrides: dict | None = None) -> dict:
        """The metrics summary (AMOTA, per-class ``label_metrics``, ...) of one configuration."""
        return metrics_from_prepared(self.prepared(preset, overrides))[0]
