"""Greedy NMS, Scale-NMS and CNMSMM's hierarchical NMS as the tracker's pre-processing, inside
the ``easypoly`` preset (nothing else changed), on duplicate-rich raw detections.

    python benchmarks/nms_compare.py --data ../shared/data/kitti \\
        --out benchmarks/results/nms_compare.json

Conditions (``benchmarks/conditions.py``): ``kitti-hard`` (PointRCNN's KITTI detections
perturbed with localisation noise, misses, near-duplicates, clutter and score noise) and
``synth`` (the synthetic world's default detector, which emits near-duplicates of 8-15 % of
its true positives, 0.5 m apart, at lower scores). Kinds (``preprocess.nms.kind``):

- ``greedy``: greedy NMS by the preset's metrics, no scale factors;
- ``scale``: the same with the preset's Scale-NMS factors (bicycle 1.4, pedestrian 1.1): the
  ``easypoly`` preset itself at threshold 0.08;
- ``hierarchical``: score threshold, Circle NMS (CenterPoint's radii times a factor), Gaussian
  Soft-NMS (IoU of the boxes enlarged by the preset's factors).

Each kind's parameters are chosen on the TRAIN part only: the grid point with the best mean
AMOTA over the two train conditions (``--part`` is never val there). On VAL every kind is
reported at its untuned setting (the paper's threshold 0.08; CenterPoint's radii, sigma 0.5,
threshold 0.1) and at its train choice; the interval is the 95 % paired scene-bootstrap
interval of the row's AMOTA minus that of greedy at its train choice (``--draws`` draws).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

from conditions import Runner, conditions, print_comparison

from easypoly.config.stages import CENTERPOINT_CIRCLE_RADIUS
from easypoly.eval.bootstrap import draw_amota, paired_bootstrap, scene_draws
from easypoly.eval.nuscenes.fast import metrics_from_prepared

CONDITIONS = ("kitti-hard", "synth")
PRESET = "easypoly"
THRESHOLDS = (0.02, 0.08, 0.2, 0.4)
RADIUS_FACTORS = (0.5, 1.0, 1.5, 2.0)
SIGMAS = (0.3, 0.5, 1.0)
SOFT_THRESHOLDS = (0.005, 0.05, 0.1)


def greedy(threshold: float) -> dict:
    return {"preprocess.nms.kind": "greedy", "preprocess.nms.scale": 1.0,
            "preprocess.nms.threshold": threshold}  # fmt: skip


def scale(threshold: float) -> dict:
    return {"preprocess.nms.kind": "scale", "preprocess.nms.threshold": threshold}


def hierarchical(radius_factor: float, sigma: float, threshold: float) -> dict:
    radius = {c: round(r * radius_factor, 4) for c, r in CENTERPOINT_CIRCLE_RADIUS.items()}
    return {
        "preprocess.nms.kind": "hierarchical",
        "preprocess.nms.circle_radius": radius,
        "preprocess.nms.soft_sigma": sigma,
        "preprocess.nms.soft_threshold": threshold,
    }


#: kind -> (untuned setting, train grid), settings as the arguments of the kind's function
KINDS = {
    "greedy": (greedy, (0.08,), [(t,) for t in THRESHOLDS]),
    "scale": (scale, (0.08,), [(t,) for t in THRESHOLDS]),
    "hierarchical": (
        hierarchical,
        (1.0, 0.5, 0.1),
        list(itertools.product(RADIUS_FACTORS, SIGMAS, SOFT_THRESHOLDS)),
    ),
}


def choose_on_train(data: Path | None, cache: Path) -> dict:
    """Per kind: every grid point's train AMOTA per condition and the chosen point."""
    runners = [Runner(c) for c in conditions(data, cache, "train", CONDITIONS)]
    out = {}
    for kind, (make, _, grid) in KINDS.items():
        trials = []
        for args in grid:
            amota = {r.condition.name: r.summary(PRESET, make(*args))["amota"] for r in runners}
            trials.append({"args": list(args), "amota": amota,
                           "mean": sum(amota.values()) / len(amota)})  # fmt: skip
            print(f"train {kind} {args}: " + ", ".join(f"{k} {v:.4f}" for k, v in amota.items()),
                  flush=True)  # fmt: skip
        best = max(trials, key=lambda t: t["mean"])
        out[kind] = {"chosen": best["args"], "trials": trials}
    return out


def report_on_val(data: Path | None, cache: Path, chosen: dict, n_draws: int) -> dict:
    """Per val condition: each kind untuned and as chosen, against greedy as chosen."""
    rows = {}
    for kind, (make, untuned, _) in KINDS.items():
        rows[f"{kind} (untuned {tuple(untuned)})"] = make(*untuned)
        rows[f"{kind} (train choice {tuple(chosen[kind])})"] = make(*chosen[kind])
    reference = f"greedy (train choice {tuple(chosen['greedy'])})"
    results = {}
    for cond in conditions(data, cache, "val", CONDITIONS):
        runner = Runner(cond)
        ref = runner.prepared(PRESET, rows[reference])
        ref_draws = draw_amota(ref, scene_draws(ref, n_draws))
        out = {}
        for name, overrides in rows.items():
            prep = ref if name == reference else runner.prepared(PRESET, overrides)
            s = metrics_from_prepared(prep)[0]
            boot = paired_bootstrap(ref, prep, n=n_draws, a_draws=ref_draws)
            out[name] = {
                "overrides": overrides,
                **{k: s[k] for k in ("amota", "amotp", "mota", "ids", "fp", "fn")},
                "reference": reference,
                "diff": boot.diff,
                "diff_ci": [boot.diff_low, boot.diff_high],
            }
        results[cond.name] = out
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="KITTI data (../shared/data/kitti)")
    parser.add_argument("--cache", type=Path, default=Path("runs/conditions"))
    parser.add_argument("--draws", type=int, default=200, help="bootstrap draws")
    parser.add_argument("--out", type=Path, default=None, help="write every figure as JSON")
    args = parser.parse_args(argv)

    start = time.perf_counter()
    train = choose_on_train(args.data, args.cache)
    chosen = {kind: t["chosen"] for kind, t in train.items()}
    print(f"\nchosen on train: {chosen} ({time.perf_counter() - start:.0f} s)\n")
    val = report_on_val(args.data, args.cache, chosen, args.draws)
    for cond, rows in val.items():
        print(f"## {cond} (val)\n")
        print_comparison("NMS", "greedy, train choice", rows)
    print(f"total {time.perf_counter() - start:.0f} s")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"train": train, "val": val}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
