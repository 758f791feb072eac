"""Check candidate changes of the ``easypoly`` preset on many draws of the TRAIN conditions,
against a rule fixed before any val figure is seen.

    python benchmarks/robust_check.py --data ../shared/data/kitti --variants variants.json

``variants.json``: ``{name: {dotted override: value}}`` (``{}`` is the preset as shipped, always
checked first). The conditions are :func:`conditions.wide_conditions` of ``--part`` (train):
the KITTI-derived clean level, the hard and model levels with three detection-noise seeds each,
and three synthetic worlds. For each variant it prints the gain over ``fastpoly`` of each group
(clean, hard, model, synthetic; a group's gain is the mean over its draws of the
ground-truth-weighted per-class AMOTA gain, as ``benchmarks/robust_tune.py`` weighs classes),
their mean + minimum (the tuning objective), and the pedestrian gain per group.

The adoption rule used for the preset's ``filter.flip_heading`` (easypoly.yaml): a change is
taken if it raises the objective by at least 0.5 points and does not lower the mean pedestrian
gain.

``--phases 0 1 2 3 4`` adds the three KITTI levels keyed from KITTI frames 1 to 4 (the same
trajectories at the same 2 Hz, other frames and other PointRCNN detections) to their groups:
five clean draws instead of one. The phase-0 clean level alone was a lucky draw for pedestrians
(easypoly's pedestrian gain there +18.4; at phases 1 to 4 -5.1, +0.8, +5.2, +7.7).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from conditions import Runner, class_gains, wide_conditions

GROUPS = ("clean", "hard", "model", "synth")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, required=True, help="KITTI data (../shared/data/kitti)"
    )
    parser.add_argument("--cache", type=Path, default=Path("runs/conditions"))
    parser.add_argument("--part", choices=("train", "val"), default="train")
    parser.add_argument("--variants", type=Path, default=None, help="JSON {name: overrides}")
    parser.add_argument(
        "--phases",
        type=int,
        nargs="+",
        default=[0],
        help="KITTI key frame phases (0-4; default 0): each further one adds the three KITTI "
        "levels keyed from that frame on to their groups",
    )
    args = parser.parse_args(argv)
    variants = {"easypoly": {}}
    if args.variants is not None:
        variants.update(json.loads(args.variants.read_text()))
    conds = wide_conditions(args.data, args.cache, args.part, phases=tuple(args.phases))
    runners = [Runner(c) for c in conds]
    base = {r.condition.name: r.summary("fastpoly")["label_metrics"] for r in runners}
    print(f"{args.part}: " + ", ".join(r.condition.name for r in runners))
    print("| variant | objective | clean / hard / model / synth | pedestrian |")
    print("|---|---:|---|---|")
    for name, overrides in variants.items():
        per = {g: [] for g in GROUPS}
        for r in runners:
            labels = r.summary("easypoly", overrides)["label_metrics"]
            group = next(g for g in GROUPS if g in r.condition.name)
            weighted, per_class = class_gains(labels, base[r.condition.name])
            per[group].append((100 * weighted, {c: 100 * g for c, g in per_class.items()}))
        overall = np.array([np.mean([g for g, _ in per[k]]) for k in GROUPS])
        ped = np.array([np.mean([c["pedestrian"] for _, c in per[k]]) for k in GROUPS])
        print(f"| {name} | {overall.mean() + overall.min():+.2f} | "
              + " / ".join(f"{x:+.2f}" for x in overall) + " | "
              + " / ".join(f"{x:+.2f}" for x in ped) + f" (mean {ped.mean():+.2f}) |",
              flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
