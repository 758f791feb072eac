"""Detector profiles of the synthetic world: fitted or set numbers kept as JSON data.

A profile file ``detector_<name>.json`` beside this module holds, per profile class, the recall
and error tables that :mod:`easypoly.sim.detector` samples from. ``class_map`` says which
profile class each simulated detection class uses (the KITTI profile has only car, pedestrian and
cyclist); ``confusion`` gives per-class label-swap probabilities.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from easypoly.errors import InputError

PROFILE_DIR = Path(__file__).resolve().parent
PROFILES: tuple[str, ...] = ("centerpoint", "kitti")

#: Keys every profile class must define (tables are ``{"range_m": [...], "value": [...]}``).
CLASS_KEYS: tuple[str, ...] = (
    "recall",
    "recall_occlusion_factor",
    "miss_persistence",
    "pos_sigma_long",
    "pos_sigma_lat",
    "pos_sigma_z",
    "size_log_bias",
    "size_log_sigma",
    "yaw_sigma",
    "yaw_flip_rate",
    "error_autocorr",
    "velocity_sigma",
    "tp_logit",
    "tp_logit_track_share",
    "score_error_slope",
    "dup_rate",
    "dup_offset_sigma",
    "dup_logit_drop",
    "fp_per_frame",
    "fp_logit",
    "fp_range_hist",
    "fp_near_object",
    "fp_persistence",
)
TABLE_KEYS = (
    "recall",
    "pos_sigma_long",
    "pos_sigma_lat",
    "pos_sigma_z",
    "size_log_sigma",
    "yaw_sigma",
    "velocity_sigma",
)


@dataclass(frozen=True)
class Profile:
    """A loaded detector profile.

    ``classes`` maps a profile class name to its parameter dict; ``class_map`` maps a simulated
    detection name (nuScenes detection class) to a profile class; ``confusion[name]`` maps other
    detection names to the probability that a true positive of ``name`` carries that label.
    """

    name: str
    score_logit_min: float
    classes: dict[str, dict]
    class_map: dict[str, str]
    confusion: dict[str, dict[str, float]]

    def params(self, detection_name: str) -> dict:
        """The parameter dict used for detections of ``detection_name``."""
        return self.classes[self.class_map[detection_name]]


def table(spec: dict, r: np.ndarray) -> np.ndarray:
    """Evaluate a range table ``{"range_m", "value"}`` at ``r`` (m): linear, clamped at the ends."""
    return np.interp(r, spec["range_m"], spec["value"])


@cache
def load_profile(name_or_path: str) -> Profile:
    """Load a built-in profile by name (``centerpoint``, ``kitti``) or a profile JSON by path."""
    path = PROFILE_DIR / f"detector_{name_or_path}.json"
    if name_or_path not in PROFILES:
        path = Path(name_or_path)
        if not path.is_file():
            raise InputError(
                f"unknown detector profile {name_or_path!r}: choose one of {', '.join(PROFILES)} "
                "or give the path of a profile JSON"
            )
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: cannot read detector profile: {error}") from None
    for key in ("name", "score_logit_min", "classes", "class_map"):
        if key not in data:
            raise InputError(f"{path}: detector profile lacks field {key!r}")
    for cls, params in data["classes"].items():
        missing = [k for k in CLASS_KEYS if k not in params]
        if missing:
            raise InputError(f"{path}: class {cls!r} lacks {', '.join(missing)}")
        for key in TABLE_KEYS:
            spec = params[key]
            if len(spec.get("range_m", ())) != len(spec.get("value", ())) or not spec["range_m"]:
                raise InputError(f"{path}: class {cls!r} field {key!r} is not a range table")
    for det_name, cls in data["class_map"].items():
        if cls not in data["classes"]:
            raise InputError(f"{path}: class_map {det_name!r} -> unknown class {cls!r}")
    return Profile(
        name=str(data["name"]),
        score_logit_min=float(data["score_logit_min"]),
        classes=data["classes"],
        class_map=data["class_map"],
        confusion=data.get("confusion", {}),
    )
