"""easypoly against fastpoly on every development condition, with paired scene-bootstrap
intervals; the paper's ablation, the additions, the matcher comparison and offline mode.

    python benchmarks/robust_compare.py --data ../shared/data/kitti --part val \\
        --tables headline ablation matchers offline --out benchmarks/results/robust_val.json

Conditions: see ``benchmarks/conditions.py`` (KITTI-derived levels clean / hard / model and the
synthetic world; converted or simulated into ``--cache`` once). Every row is tracked and scored
with the fast evaluator (equal to the devkit). The interval is the 95 % percentile interval of
the row's AMOTA minus its reference's (fastpoly; for the offline table, easypoly online) over
``--draws`` paired draws of the scenes (every row is scored on the same draws).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from conditions import Runner, conditions, print_comparison

from easypoly.eval.bootstrap import draw_amota, paired_bootstrap, scene_draws
from easypoly.eval.nuscenes.fast import metrics_from_prepared

DTO_DMM = {"association.matcher": "dto", "filter.dmm.enabled": True}
#: Fast-Poly's motion models of the classes easypoly tracks at constant acceleration (cars,
#: bicycles) or velocity (pedestrians)
FASTPOLY_MODELS = {
    "motion.model.car": "ctra",
    "motion.model.bicycle": "bicycle",
    "motion.model.pedestrian": "ctra",
}
#: the additions beyond the paper, switched back off
NO_ADDITIONS = {
    "lifecycle.hits_tau": 0.0,
    "association.low_score.enabled": False,
    "filter.dmm.weight_floor": 0.0,
    "filter.flip_heading": False,
    **FASTPOLY_MODELS,
}
#: The paper's ablation, built up from Fast-Poly (OS): DTO, then DMM (confidence-weighted update
#: with w = score, adaptive R / Q), then the life-cycle adjustment (LM: score filter, decay,
#: max_age 20, Bicycle geometry), then the free parameters of the easypoly preset, then each of
#: its additions.
ABLATION = {
    "OS (fastpoly)": ("fastpoly", {}),
    "+ DTO": ("fastpoly", {"association.matcher": "dto"}),
    "+ DTO + DMM": ("fastpoly", DTO_DMM),
    "+ DTO + DMM + LM": ("fastpoly+easypoly_lm", DTO_DMM),
    "+ free parameters": ("easypoly", NO_ADDITIONS),
    "+ hit-count score factor": (
        "easypoly",
        {k: v for k, v in NO_ADDITIONS.items() if k != "lifecycle.hits_tau"},
    ),
    "+ low-score stage": (
        "easypoly",
        {"filter.dmm.weight_floor": 0.0, "filter.flip_heading": False, **FASTPOLY_MODELS},
    ),
    "+ DMM weight floor": ("easypoly", {"filter.flip_heading": False, **FASTPOLY_MODELS}),
    "+ heading flip": ("easypoly", FASTPOLY_MODELS),
    "+ CA for cars and bicycles, CV for pedestrians (= easypoly)": ("easypoly", {}),
}
HEADLINE = {"fastpoly": ("fastpoly", {}), "easypoly": ("easypoly", {})}
MATCHERS = {
    f"easypoly, {m}": ("easypoly", {"association.matcher": m})
    for m in ("mnn", "greedy", "hungarian", "dto")
}
OFFLINE = {
    "easypoly (online)": ("easypoly", {}),
    "easypoly --offline": ("easypoly", {"offline.enabled": True}),
    "fastpoly --offline": ("fastpoly", {"offline.enabled": True}),
}
#: table -> (rows, reference row)
TABLES = {
    "headline": (HEADLINE, "fastpoly"),
    "ablation": (ABLATION, "OS (fastpoly)"),
    "matchers": (MATCHERS, None),
    "offline": (OFFLINE, "easypoly (online)"),
}
FASTPOLY = ("fastpoly", {})


class _Scored:
    """Each configuration of one condition tracked, prepared and scored on the bootstrap draws
    once (the draws are those of the condition's scenes, shared by every configuration)."""

    def __init__(self, runner: Runner, n_draws: int) -> None:
        self.runner = runner
        self.draws = scene_draws(runner.prepared(*FASTPOLY), n_draws)
        self._cache: dict[str, tuple] = {}

    def __call__(self, spec: tuple[str, dict]) -> tuple:
        """(prepared boxes, (draw AMOTA (n,), per class)) of ``(preset, overrides)``."""
        key = json.dumps(spec, sort_keys=True)
        if key not in self._cache:
            prep = self.runner.prepared(*spec)
            self._cache[key] = (prep, draw_amota(prep, self.draws))
        return self._cache[key]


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
        scored = _Scored(Runner(cond), args.draws)
        rows: dict = {}
        for table in args.tables:
            specs, reference = TABLES[table]
            ref_prep, ref_draws = scored(specs[reference] if reference else FASTPOLY)
            out = {}
            for name, spec in specs.items():
                prep, _ = scored(spec)
                summary = metrics_from_prepared(prep)[0]
                boot = paired_bootstrap(ref_prep, prep, n=args.draws, a_draws=ref_draws)
                out[name] = {
                    "amota": summary["amota"],
                    "amotp": summary["amotp"],
                    "mota": summary["mota"],
                    "ids": summary["ids"],
                    "fp": summary["fp"],
                    "fn": summary["fn"],
                    "reference": reference or "fastpoly",
                    "diff": boot.diff,
                    "diff_ci": [boot.diff_low, boot.diff_high],
                    "per_class": {
                        c: {"reference": a, "amota": b, "diff_ci": [lo, hi]}
                        for c, (a, b, lo, hi) in boot.per_class.items()
                    },
                }
            rows[table] = out
        results[cond.name] = rows
        print(f"\n## {cond.name} ({args.part}, {time.perf_counter() - start:.0f} s)\n")
        for table in args.tables:
            print_comparison(table, TABLES[table][1] or "fastpoly", rows[table])
        if "headline" in rows:
            per = rows["headline"]["easypoly"]["per_class"]
            print(
                "per class, easypoly - fastpoly AMOTA points (95 % CI): "
                + ", ".join(
                    f"{c} {100 * (v['amota'] - v['reference']):+.2f} "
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
