"""The fast evaluator against the official devkit (``TrackingEval``) on small simulated worlds.

Every figure of ``metrics_summary`` and every per-threshold value of ``metrics_details`` must
agree to 1e-6. The worlds (B's simulator) carry ground truth without points and beyond the class
range; bike racks are added around some bicycles and motorcycles. Submissions are perturbed
ground truth (``easypoly.sim.perturb``): exact boxes, jitter, gaps, id switches and swaps, false
positives, near duplicates, wrong classes, empty samples, score variation, a class left out.
The devkit is slow: keep the world at 2 scenes x 10 samples.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("nuscenes")
pytest.importorskip("motmetrics")

from easypoly.eval.nuscenes.fast import evaluate_fast  # noqa: E402
from easypoly.sim import simulate_world  # noqa: E402
from easypoly.sim.perturb import (  # noqa: E402
    PERFECT,
    Perturbation,
    perturbed_submission,
)

CROWDED = Perturbation(jitter=1.0, far=0.2, swap=0.2, duplicate=0.5, false_positives=3.0)
HARSH = Perturbation(
    drop=0.3,
    new_id=0.08,
    swap=0.08,
    jitter=0.7,
    exact_tracks=0.3,
    far=0.1,
    false_positives=4.0,
    duplicate=0.25,
    wrong_class=0.1,
    empty_sample=0.15,
    score_noise=0.3,
)


def _add_bike_racks(dataroot: Path, version: str, seed: int) -> int:
    """Add a bike rack around some bicycle / motorcycle annotations (and a few elsewhere);
    return how many surround a bike."""
    rng = np.random.default_rng(seed)
    table = dataroot / version
    load = lambda name: json.loads((table / f"{name}.json").read_text())  # noqa: E731
    categories = load("category")
    rack_cat = next(c["token"] for c in categories if c["name"] == "static_object.bicycle_rack")
    bike_cats = {
        c["token"] for c in categories if c["name"] in ("vehicle.bicycle", "vehicle.motorcycle")
    }
    instances = load("instance")
    bikes = {i["token"] for i in instances if i["category_token"] in bike_cats}
    anns = load("sample_annotation")
    chosen = [a for a in anns if a["instance_token"] in bikes and rng.random() < 0.3]
    n_bikes = len(chosen)
    chosen += [anns[int(i)] for i in rng.integers(0, len(anns), 5)]
    for n, ann in enumerate(chosen):
        inst = f"rack-instance-{n}"
        yaw = rng.uniform(-np.pi, np.pi)
        centre = np.array(ann["translation"]) + np.r_[rng.normal(0, 0.8, 2), 0.0]
        instances.append(
            {
                "token": inst,
                "category_token": rack_cat,
                "nbr_annotations": 1,
                "first_annotation_token": f"rack-{n}",
                "last_annotation_token": f"rack-{n}",
            }
        )
        anns.append(
            {
                "token": f"rack-{n}",
                "sample_token": ann["sample_token"],
                "instance_token": inst,
                "visibility_token": "4",
                "attribute_tokens": [],
                "translation": centre.tolist(),
                "size": [2.5, 4.0, 2.0],
                "rotation": [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)],
                "prev": "",
                "next": "",
                "num_lidar_pts": 5,
                "num_radar_pts": 0,
            }
        )
    (table / "instance.json").write_text(json.dumps(instances))
    (table / "sample_annotation.json").write_text(json.dumps(anns))
    return n_bikes


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    out = tmp_path_factory.mktemp("fast_parity_world")
    w = simulate_world(out, scenes=2, samples=10, seed=11, density=0.6)
    assert _add_bike_racks(w.dataroot, w.version, seed=5) > 0
    return w


def _devkit(world, results: Path, out: Path) -> tuple[dict, dict]:
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.tracking.evaluate import TrackingEval

    TrackingEval(
        config_factory("tracking_nips_2019"),
        str(results),
        world.split,
        str(out),
        world.version,
        str(world.dataroot),
        verbose=False,
    ).main(render_curves=False)
    summary = json.loads((out / "metrics_summary.json").read_text())
    details = json.loads((out / "metrics_details.json").read_text())
    return summary, details


def _close(a: float, b: float) -> bool:
    if a is None or b is None:
        return a is b
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-6


def _assert_same(fast: dict, fast_details: dict, ref: dict, ref_details: dict) -> None:
    bad = [
        (metric, cls, value, fast["label_metrics"][metric][cls])
        for metric, per_class in ref["label_metrics"].items()
        for cls, value in per_class.items()
        if not _close(value, fast["label_metrics"][metric][cls])
    ]
    bad += [
        (m, "all", ref[m], fast[m]) for m in ref["label_metrics"] if not _close(ref[m], fast[m])
    ]
    for cls, data in ref_details.items():
        for key, values in data.items():
            mine = fast_details[cls][key]
            bad += [
                (key, cls, i, v, w)
                for i, (v, w) in enumerate(zip(values, mine, strict=True))
                if not _close(v, w)
            ]
    assert not bad, bad[:20]
    assert fast["cfg"] == ref["cfg"]
    assert fast["meta"] == ref["meta"]
    assert set(fast) == set(ref)


@pytest.mark.parametrize(
    ("name", "perturbation", "seed", "drop_class"),
    [
        ("perfect", PERFECT, 0, None),
        ("mixed", Perturbation(), 1, None),
        ("crowded", CROWDED, 3, None),
        ("harsh", HARSH, 2, "car"),
    ],
)
def test_fast_matches_devkit(world, tmp_path, name, perturbation, seed, drop_class):
    sub = perturbed_submission(
        world.dataroot, world.version, world.split, seed=seed, perturbation=perturbation
    )
    if drop_class:  # a class with ground truth but no result: the devkit's worst values
        sub["results"] = {
            t: [b for b in boxes if b["tracking_name"] != drop_class]
            for t, boxes in sub["results"].items()
        }
    results = tmp_path / f"{name}.json"
    results.write_text(json.dumps(sub))
    ref, ref_details = _devkit(world, results, tmp_path / "devkit")
    fast = evaluate_fast(world.dataroot, world.version, world.split, results, tmp_path / "fast")
    fast_details = json.loads((tmp_path / "fast" / "metrics_details.json").read_text())
    on_disk = json.loads((tmp_path / "fast" / "metrics_summary.json").read_text())
    assert on_disk["label_metrics"].keys() == fast["label_metrics"].keys()
    _assert_same(fast, fast_details, ref, ref_details)
    if name == "perfect":
        assert ref["ids"] == 0
