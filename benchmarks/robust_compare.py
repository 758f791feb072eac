"""easypoly against fastpoly on every development condition, with paired scene-bootstrap
intervals; the paper's ablation and the matcher comparison on each condition.

    python benchmarks/robust_compare.py --data ../shared/data/kitti --part val \\
        --tables headline ablation matchers --out benchmarks/results/robust_val.json

Conditions: see ``benchmarks/conditions.py`` (KITTI-derived levels clean / hard / model and the
synthetic world; converted or simulated into ``--cache`` once). Every row is tracked and scored
with the fast evaluator (equal to the devkit); the interval is the 95 % percentile interval of
the row's AMOTA minus fastpoly's over ``--draws`` paired draws of the scenes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from conditions import Runner, conditions

from easypoly.eval.bootstrap import paired_bootstrap
from easypoly.eval.nuscenes_fast import metrics_from_prepared

#: The paper's ablation, built up from Fast-Poly (OS): DTO, then DMM (confidence-weighted
#: update, adaptive R / Q), then the life-cycle adjustment (LM), then the free parameters and
#: additions of the ``easypoly`` preset.
ABLATION = {
    "OS (fastpoly)": ("fastpoly", {}),
    "+ DTO": ("fastpoly", {"association.matcher": "dto"}),
    "+ DTO + DMM": ("fastpoly", {"association.matcher": "dto", "filter.dmm.enabled": True}),
    "+ DTO + DMM + LM": (
        "fastpoly+easypoly_lm",
        {"association.matcher": "dto", "filter.dmm.enabled": True},
    ),
    "easypoly (+ free parameters, additions)": ("easypoly", {}),
}
HEADLINE = {"fastpoly": ("fastpoly", {}), "easypoly": ("easypoly", {})}
MATCHERS = {
    f"easypoly, {m}": ("easypoly", {"association.matcher": m})
    for m in ("mnn", "greedy", "hungarian", "dto")
}
TABLES = {"headline": HEADLINE, "ablation": ABLATION, "matchers": MATCHERS}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="KITTI data (../shared/data/kitti)")
    parser.add_argument("--cache", type=Path, default=Path("runs/conditions"))
    parser.add_argument("--part", choices=("train", "val"), default="val")
    parser.add_argument("--conditions", nargs="+", default=None, help="names (default: all)")
    parser.add_argument("--tables", nargs="+", choices=sorted(TABLES), default=["headline"])
    parser.add_argument("--draws", type=int, default=200, help="bootstrap draws")
    parser.add_argument("--out", type=Path, default=None, help="write every figure as JSON")
    args = parser.parse_args(argv)

    results: dict = {}
    for cond in conditions(args.data, args.cache, args.part, args.conditions):
        start = time.perf_counter()
        runner = Runner(cond)
        base = runner.prepared("fastpoly")
        rows = {}
        for table in args.tables:
            for name, (preset, overrides) in TABLES[table].items():
                if name in rows:
                    continue
                prep = base if (preset, overrides) == ("fastpoly", {}) else None
                prep = prep or runner.prepared(preset, overrides)
                summary = metrics_from_prepared(prep)[0]
                boot = paired_bootstrap(base, prep, n=args.draws)
                rows[name] = {
                    "amota": summary["amota"],
                    "amotp": summary["amotp"],
                    "mota": summary["mota"],
                    "ids": summary["ids"],
                    "fp": summary["fp"],
                    "fn": summary["fn"],
                    "diff": boot.diff,
                    "diff_ci": [boot.diff_low, boot.diff_high],
                    "per_class": {
                        c: {"fastpoly": a, "amota": b, "diff_ci": [lo, hi]}
                        for c, (a, b, lo, hi) in boot.per_class.items()
                    },
                }
        results[cond.name] = rows
        print(f"\n## {cond.name} ({args.part}, {time.perf_counter() - start:.0f} s)\n")
        for table in args.tables:
            print("| configuration | AMOTA | vs fastpoly (95 % CI) | MOTA | IDS | FP | FN |")
            print("|---|---|---|---|---|---|---|")
            for name in TABLES[table]:
                r = rows[name]
                lo, hi = r["diff_ci"]
                print(
                    f"| {name} | {r['amota']:.3f} | {100 * r['diff']:+.2f} "
                    f"[{100 * lo:+.2f}, {100 * hi:+.2f}] | {r['mota']:.3f} | {r['ids']:.0f} "
                    f"| {r['fp']:.0f} | {r['fn']:.0f} |"
                )
            print()
        if "easypoly" in rows:
            per = rows["easypoly"]["per_class"]
            print(
                "per class, easypoly - fastpoly AMOTA points (95 % CI): "
                + ", ".join(
                    f"{c} {100 * (v['amota'] - v['fastpoly']):+.2f} "
                    f"[{100 * v['diff_ci'][0]:+.2f}, {100 * v['diff_ci'][1]:+.2f}]"
                    for c, v in per.items()
                ),
                flush=True,
            )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
