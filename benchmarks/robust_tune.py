"""Choose the ``easypoly`` preset's free parameters on the TRAIN part of every development
condition at once (Optuna), so that the preset is good everywhere rather than best on one.

    python benchmarks/robust_tune.py --data ../shared/data/kitti --trials 300 --timeout 3600 \\
        --out benchmarks/results/robust_tune.json

Objective: with g_c the gain over fastpoly on condition c (KITTI-derived clean / hard / model
levels of the train sequences and the synthetic training world), maximise ``mean_c g_c +
min_c g_c`` (a trial must not buy its mean gain with a loss on one condition). g_c is the mean
of the per-class AMOTA gains weighted by ``min(1, ground-truth boxes / 1000)``: the KITTI train
sequences hold only ~100 cyclist and ~300 pedestrian boxes at 2 Hz, whose AMOTA swings by tens
of points with a track or two (scene bootstrap), and a search would otherwise chase that noise.
Only the parameters the paper leaves free are searched (:func:`sample`): association
thresholds, death thresholds, the output rule, how the paper's decay values apply (subtract or
multiply), the score update, the DMM clamp and weight floor, scales of Fast-Poly's noise, and
the additions beyond the paper (constant-velocity coasting of unmatched tracks, the hit-count
factor of the output score, the low-score association stage);
the paper's values (score filter, NMS, decay values, max_age, Bicycle geometry, DMM factors and
thresholds, DTO) stay as the preset has them. Report on val with
``benchmarks/robust_compare.py``; never tune on val.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from conditions import Runner, class_gains, conditions

from easypoly.config import load_config

FASTPOLY = load_config("fastpoly")
STAGE1 = FASTPOLY.association.stage1.threshold.root
DEATH = FASTPOLY.lifecycle.death.threshold.root
#: Fast-Poly's fixed noise per class (the easypoly preset inherits it); the search scales it
NOISE = {
    name: {k: dict(v) for k, v in params.items() if k.endswith("_fixed")}
    for name, params in FASTPOLY.motion.params.root.items()
    if name != "default"
}


def overrides(p: dict) -> dict:
    """Dotted overrides of the ``easypoly`` preset from the sampled parameters ``p``."""
    scale = {"q_fixed": p["q_mult"], "r_fixed": p["r_mult"], "p0_fixed": 1.0}
    return {
        "association.stage1.threshold": {
            k: round(v + p["stage1_offset"], 4) for k, v in STAGE1.items()
        },
        "association.stage2.threshold": round(p["stage2"], 4),
        "lifecycle.death.threshold": {k: round(v * p["death_factor"], 5) for k, v in DEATH.items()},
        "lifecycle.punish_num": p["punish_num"],
        "lifecycle.score_predict.mode": p["decay_mode"],
        "lifecycle.score_update": p["score_update"],
        "filter.dmm.scale_min": round(p["scale_min"], 4),
        "filter.dmm.scale_max": round(p["scale_max"], 4),
        "filter.dmm.weight_floor": round(p["weight_floor"], 3),
        "motion.coast": p["coast"],
        "lifecycle.hits_tau": round(p["hits_tau"], 3),
        "association.low_score.enabled": p["low_score"],
        "association.low_score.min_score": round(p["low_min"], 3),
        "association.low_score.threshold": round(p["low_threshold"], 3),
        "motion.params": {
            name: {
                key: {kind: round(v * scale[key], 5) for kind, v in values.items()}
                for key, values in noise.items()
            }
            for name, noise in NOISE.items()
        },
    }


def sample(trial) -> dict:
    """Draw one set of free parameters."""
    return {
        "stage1_offset": trial.suggest_float("stage1_offset", -0.3, 0.3),
        "stage2": trial.suggest_float("stage2", 0.4, 1.6),
        "death_factor": trial.suggest_float("death_factor", 0.1, 5.0, log=True),
        "punish_num": trial.suggest_int("punish_num", 0, 3),
        "decay_mode": trial.suggest_categorical("decay_mode", ["multiply", "minus"]),
        "score_update": trial.suggest_categorical("score_update", ["parallel", "detection"]),
        "scale_min": trial.suggest_float("scale_min", 0.03, 1.0, log=True),
        "scale_max": trial.suggest_float("scale_max", 1.0, 10.0, log=True),
        "weight_floor": trial.suggest_float("weight_floor", 0.0, 1.0),
        "q_mult": trial.suggest_float("q_mult", 0.1, 10.0, log=True),
        "r_mult": trial.suggest_float("r_mult", 0.1, 10.0, log=True),
        "coast": trial.suggest_categorical("coast", [False, True]),
        "hits_tau": trial.suggest_float("hits_tau", 0.0, 3.0),
        "low_score": trial.suggest_categorical("low_score", [False, True]),
        "low_min": trial.suggest_float("low_min", 0.0, 0.12),
        "low_threshold": trial.suggest_float("low_threshold", 0.4, 1.6),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="KITTI data (../shared/data/kitti)")
    parser.add_argument("--cache", type=Path, default=Path("runs/conditions"))
    parser.add_argument("--conditions", nargs="+", default=None)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--timeout", type=float, default=None, help="seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--start", type=Path, default=None, help="JSON parameters to try first")
    parser.add_argument("--out", type=Path, default=None, help="write the study's best (JSON)")
    parser.add_argument("--log", type=Path, default=None, help="append every trial (JSON lines)")
    args = parser.parse_args(argv)
    import optuna

    runners = [Runner(c) for c in conditions(args.data, args.cache, "train", args.conditions)]
    names = [r.condition.name for r in runners]
    base = {r.condition.name: r.summary("fastpoly")["label_metrics"] for r in runners}

    def gain(name: str, labels: dict) -> float:
        """Ground-truth-weighted mean per-class AMOTA gain over fastpoly on condition ``name``."""
        return class_gains(labels, base[name])[0]

    shipped = {
        r.condition.name: gain(r.condition.name, r.summary("easypoly")["label_metrics"])
        for r in runners
    }
    print("easypoly as shipped, gain:", {k: round(v, 4) for k, v in shipped.items()}, flush=True)

    def objective(trial) -> float:
        start = time.perf_counter()
        extra = overrides(sample(trial))
        gains = {
            r.condition.name: gain(r.condition.name, r.summary("easypoly", extra)["label_metrics"])
            for r in runners
        }
        g = np.array([gains[n] for n in names])
        value = float(g.mean() + g.min())
        trial.set_user_attr("gains", gains)
        if args.log:
            with args.log.open("a") as log:
                log.write(
                    json.dumps({"value": value, "params": trial.params, "gains": gains}) + "\n"
                )
        print(
            f"trial {trial.number} ({time.perf_counter() - start:.0f} s): {value:+.4f} "
            + " ".join(f"{n} {100 * gains[n]:+.2f}" for n in names)
            + f" {trial.params}",
            flush=True,
        )
        return value

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        direction="maximize", sampler=optuna.samplers.TPESampler(seed=args.seed)
    )
    if args.start:
        study.enqueue_trial(json.loads(args.start.read_text())["params"])
    study.optimize(objective, n_trials=args.trials, timeout=args.timeout)
    best = study.best_trial
    print(f"best {best.value:+.4f}: {best.params}")
    print(json.dumps(overrides(best.params), indent=1))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        record = {
            "value": best.value,
            "params": best.params,
            **best.user_attrs,
            "fastpoly": base,
            "trials": len(study.trials),
        }
        args.out.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
