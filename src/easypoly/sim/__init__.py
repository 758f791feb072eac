"""Test data: a synthetic nuScenes-format world with simulated detections; perturbed
ground-truth submissions (:mod:`.perturb`).

``simulate_world(out_dir)`` draws the ground truth (:mod:`.world`; the data model in
:mod:`.truth`, agents in :mod:`.agents` and :mod:`.scene`, their motion in :mod:`.motion`,
occlusion in :mod:`.occlusion`), runs a simulated detector
calibrated by a profile (:mod:`.profiles`, :mod:`.detector`; ``kitti`` fitted on KITTI PointRCNN
by ``scripts/calibrate_detector.py``, ``centerpoint`` harsher, the default) and writes the
devkit-loadable tables plus ``detections.json`` (:mod:`.writer`). Deterministic in ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from easypoly.errors import InputError

DEFAULT_VERSION = "v1.0-synth"
DEFAULT_SPLIT = "synth_val"
DETECTIONS_FILE = "detections.json"
#: Split names the devkit resolves from its hard-coded nuScenes scene lists, not splits.json.
PREDEFINED_SPLITS = frozenset(
    {"train", "val", "test", "mini_train", "mini_val", "train_detect", "train_track"}
)


@dataclass(frozen=True)
class World:
    """Where a simulated world was written: the dataroot, version, split and detection file."""

    dataroot: Path
    version: str
    split: str
    detections_path: Path


def simulate_world(
    out_dir: str | Path,
    *,
    scenes: int = 10,
    samples: int = 40,
    seed: int = 0,
    detector: str = "centerpoint",
    density: float = 1.0,
    version: str = DEFAULT_VERSION,
    split: str = DEFAULT_SPLIT,
) -> World:
    """Simulate ``scenes`` scenes of ``samples`` key frames (2 Hz) and write them under ``out_dir``.

    ``detector`` is a profile name (``centerpoint``, ``kitti``) or a profile JSON path;
    ``density`` scales the number of agents per scene. Writes ``<out_dir>/<version>/*.json``
    (13 tables and ``splits.json``), ``<out_dir>/maps/*.png`` and ``<out_dir>/detections.json``.
    """
    from easypoly import progress
    from easypoly.sim.detector import simulate_detections
    from easypoly.sim.profiles import load_profile
    from easypoly.sim.world import generate_truth
    from easypoly.sim.writer import write_dataroot

    if int(scenes) < 1:
        raise InputError(f"scenes must be at least 1, got {scenes}")
    if int(samples) < 2:
        raise InputError(f"samples must be at least 2, got {samples}")
    if not density > 0:
        raise InputError(f"density must be positive, got {density}")
    if not version or "/" in version or not split:
        raise InputError(f"invalid version {version!r} or split {split!r}")
    if split in PREDEFINED_SPLITS:
        raise InputError(
            f"split {split!r} is one of the devkit's predefined nuScenes splits, which it reads "
            "from its own scene lists; choose another name (default synth_val)"
        )
    profile = load_profile(detector)
    dataroot = Path(out_dir)
    with progress.bar(total=4, desc="simulating: world", unit="step") as bar:
        truth = generate_truth(int(scenes), int(samples), int(seed), float(density))
        bar.update()
        bar.set_description_str("simulating: detector")
        dets = simulate_detections(truth, profile, int(seed))
        bar.update()
        bar.set_description_str("simulating: tables")
        _, sample_tokens = write_dataroot(truth, dataroot, version, split, int(seed))
        bar.update()
        bar.set_description_str("simulating: detections")
        _write_sim_detections(dets, sample_tokens, dataroot, profile, scenes, samples, seed,
                              density)  # fmt: skip
        bar.update()
    return World(
        dataroot=dataroot, version=version, split=split, detections_path=dataroot / DETECTIONS_FILE
    )


def _write_sim_detections(dets, sample_tokens, dataroot, profile, scenes, samples, seed, density):
    from easypoly.datasets.nuscenes.submission import DEFAULT_META
    from easypoly.sim.writer import write_detections

    meta = {
        **DEFAULT_META,
        "simulator": {
            "detector": profile.name,
            "seed": int(seed),
            "scenes": int(scenes),
            "samples": int(samples),
            "density": float(density),
        },
    }
    write_detections(dets, sample_tokens, dataroot / DETECTIONS_FILE, meta)


__all__ = ["DEFAULT_SPLIT", "DEFAULT_VERSION", "World", "simulate_world"]
