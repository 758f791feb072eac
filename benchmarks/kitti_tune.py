"""Tune the KITTI preset with Optuna on the train split only (never on val).

This tuned the round 1-5 ``kitti`` preset; the current preset is chosen by cross-validation
(``benchmarks/kitti_cv.py``). Its studies start from the current ``kitti`` preset's values where
they lie in this search space.

Each class is tuned on its own, one process per class side by side (the tracker never lets
classes compete, and every parameter sampled here is per class, life-cycle and matcher
included, so it only touches its class): objective = sAMOTA + MOTA at 3D IoU 0.25 on
``splits/train.seqmap``, evaluated with exact track means (``exact_means=True``: without the
reference's re-averaging drift, which otherwise adds several points of noise per trial on the
few, long pedestrian and cyclist tracks of train; see :mod:`easypoly.eval.kitti.mot`). The first
trials are the current preset's values, a plain start and an AB3DMOT-like life-cycle.
``--merge`` joins the per-class winners into one preset, prints the YAML and optionally
writes it; a class takes its winner only when the train gain over the
current preset exceeds ``--min-se`` (2) jackknife standard errors over the train sequences
(the train split holds few pedestrians and cyclists), else it keeps its preset values::

    for c in car pedestrian cyclist; do
        /work/venv/bin/python benchmarks/kitti_tune.py --classes $c --trials 200 --timeout 600 &
    done; wait
    /work/venv/bin/python benchmarks/kitti_tune.py --merge \
        --write-preset src/easypoly/config/presets/kitti.yaml

``--jackknife JSON`` only prints that gain and SE for given overrides (how much train can tell
about a change)::

    /work/venv/bin/python benchmarks/kitti_tune.py --classes pedestrian \
        --jackknife '{"lifecycle.punish_num": {"pedestrian": 3}}'

DMM stays off (``filter.dmm`` is one setting for every class). NMS is on, with a per-class
threshold (1.0: no box is suppressed).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from easypoly.config import config_to_yaml, load_config
from easypoly.config.schema import for_class
from easypoly.datasets.kitti import read_labels
from easypoly.datasets.kitti.run import load_split_inputs, track_split
from easypoly.eval.kitti.mot import evaluate_class

CLASSES = ("car", "pedestrian", "cyclist")
KITTI_TYPE = {"car": "Car", "pedestrian": "Pedestrian", "cyclist": "Cyclist"}
#: settings shared by every class, fixed while tuning
FIXED = {"association.stage2.enabled": True, "preprocess.nms.enabled": True,
         "filter.dmm.enabled": False}  # fmt: skip
MODEL_NOISE = {
    "cv": ("accel_std", "yaw_rate_std"),
    "ca": ("jerk_std", "yaw_rate_std"),
    "ctra": ("jerk_std", "yaw_accel_std"),
    "bicycle": ("jerk_std", "yaw_rate_std"),
}
METRIC_RANGE = {  # cost = 1 - similarity: IoU in [0, 1], GIoU in [-1, 1], distances in m
    "iou_3d": (0.3, 0.99),
    "iou_bev": (0.3, 0.99),
    "giou_3d": (0.4, 1.95),
    "giou_bev": (0.4, 1.95),
    "a_giou_3d": (0.4, 1.95),
    "a_giou_bev": (0.4, 1.95),
    "d_eucl": (0.3, 6.0),
}


def sample(trial, cls: str) -> dict:
    """Dotted overrides for class ``cls`` (per-class values keyed by the class name)."""
    model = trial.suggest_categorical("model", list(MODEL_NOISE))
    params = {
        "pos_std": trial.suggest_float("pos_std", 0.01, 1.0, log=True),
        "yaw_std": trial.suggest_float("yaw_std", 0.01, 1.0, log=True),
        "init_vel_std_unknown": trial.suggest_float("init_vel_std", 0.5, 20.0, log=True),
    }
    for name in MODEL_NOISE[model]:
        params[name] = trial.suggest_float(name, 0.05, 20.0, log=True)
    m1 = trial.suggest_categorical("metric1", list(METRIC_RANGE))
    m2 = trial.suggest_categorical("metric2", ["a_giou_bev", "giou_bev", "d_eucl"])
    use2 = trial.suggest_categorical("stage2", [True, False])
    t2 = trial.suggest_float("threshold2", *METRIC_RANGE[m2]) if use2 else -1.0
    out = {
        "classes": [cls],
        "preprocess.score_threshold": {cls: trial.suggest_float("score_threshold", 0.0, 0.9)},
        "preprocess.nms.threshold": {cls: trial.suggest_float("nms", 0.05, 1.0)},
        "motion.model": {cls: model},
        "motion.params": {cls: params},
        "filter.size.mode": {cls: trial.suggest_categorical("size_mode", ["median", "mean"])},
        "filter.size.window": {cls: trial.suggest_int("size_window", 1, 8)},
        "association.stage1.metric": {cls: m1},
        "association.stage1.threshold": {cls: trial.suggest_float("threshold1", *METRIC_RANGE[m1])},
        "association.stage2.metric": {cls: m2},
        "association.stage2.threshold": {cls: t2},
        "lifecycle.max_age": {cls: trial.suggest_int("max_age", 1, 60)},
        "lifecycle.score_predict.decay": {cls: trial.suggest_float("decay", 0.05, 1.0)},
        "lifecycle.death.threshold": {cls: trial.suggest_float("death", 0.0, 0.6)},
        "lifecycle.min_hit": {cls: trial.suggest_int("min_hit", 1, 4)},
        "lifecycle.punish_num": {cls: trial.suggest_int("punish_num", 0, 3)},
        "lifecycle.score_update": {
            cls: trial.suggest_categorical("score_update", ["parallel", "detection", "multiply"])
        },
        "association.matcher": {
            cls: trial.suggest_categorical("matcher", ["hungarian", "dto", "greedy"])
        },
    }
    return {**out, **FIXED}


def tuned_config(overrides: dict):
    """The kitti preset with ``overrides``; a class whose motion parameters are overridden
    gets only those (not merged with the preset's, which may belong to another model)."""
    data = load_config("kitti").to_dict()
    for cls in overrides.get("motion.params", {}):
        data["motion"]["params"].pop(cls, None)
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base.yaml"
        base.write_text(yaml.safe_dump(data, sort_keys=False))
        return load_config(base, overrides)


def score(overrides: dict, inputs, labels, seqmap, classes) -> dict[str, dict]:
    """Track train with ``overrides`` over the kitti preset; figures per class."""
    config = tuned_config(overrides)
    results, run = track_split(config, inputs, None)
    out = {c: evaluate_class(labels, results, seqmap, c, 0.25, exact_means=True) for c in classes}
    for c in out:
        out[c]["fps"] = run.fps
    return out


def objective_value(res: dict) -> float:
    return 100.0 * (res["sAMOTA"] + res["MOTA"])


START = {  # a sensible first trial (constant velocity, GIoU 3D, no stage 2)
    "model": "cv", "pos_std": 0.05, "yaw_std": 0.3, "init_vel_std": 10.0, "accel_std": 2.0,
    "yaw_rate_std": 0.5, "metric1": "giou_3d", "threshold1": 1.2, "metric2": "a_giou_bev",
    "stage2": False, "score_threshold": 0.0, "nms": 1.0, "size_mode": "median",
    "size_window": 3, "max_age": 3, "decay": 0.5, "death": 0.0, "min_hit": 1, "punish_num": 1,
    "score_update": "parallel", "matcher": "hungarian",
}  # fmt: skip
AB3DMOT_LIKE = {  # its life-cycle: max_age 2, min_hits 3, output the detection score
    **START, "max_age": 2, "min_hit": 3, "punish_num": 0, "score_update": "detection",
    "threshold1": 1.5,
}  # fmt: skip


def preset_params(cls: str) -> dict | None:
    """The current kitti preset's values for class ``cls`` as trial parameters of :func:`sample`;
    None when they lie outside this search space (e.g. the cross-validated preset's ``cv_box``
    with fixed noise, see ``benchmarks/kitti_cv.py``)."""
    config = load_config("kitti")
    motion, assoc, life = config.motion, config.association, config.lifecycle
    model = motion.model.get(cls)
    noise = motion.params.get(cls)
    needed = ("pos_std", "yaw_std", "init_vel_std_unknown", *MODEL_NOISE.get(model, ("?",)))
    if not all(k in noise for k in needed):
        return None
    threshold2 = assoc.stage2.threshold.get(cls)

    params = {
        "model": model,
        "pos_std": noise["pos_std"],
        "yaw_std": noise["yaw_std"],
        "init_vel_std": noise["init_vel_std_unknown"],
        **{name: noise[name] for name in MODEL_NOISE[model]},
        "metric1": assoc.stage1.metric.get(cls),
        "threshold1": assoc.stage1.threshold.get(cls),
        "metric2": assoc.stage2.metric.get(cls),
        "stage2": threshold2 > 0,
        "score_threshold": config.preprocess.score_threshold.get(cls),
        "nms": config.preprocess.nms.threshold.get(cls) if config.preprocess.nms.enabled else 1.0,
        "size_mode": config.filter.size.mode.get(cls),
        "size_window": config.filter.size.window.get(cls),
        "max_age": life.max_age.get(cls),
        "decay": life.score_predict.decay.get(cls),
        "death": life.death.threshold.get(cls),
        "min_hit": for_class(life.min_hit, cls),
        "punish_num": for_class(life.punish_num, cls),
        "score_update": for_class(life.score_update, cls),
        "matcher": for_class(assoc.matcher, cls),
    }
    if params["stage2"]:
        params["threshold2"] = threshold2
    return params


def tune_class(
    cls,
    inputs,
    labels,
    seqmap,
    trials,
    timeout,
    seed,
    out_dir: Path,
    warm: list[dict],
    min_se: float | None = None,
) -> dict:
    """One Optuna study for class ``cls``; writes ``out_dir/<cls>.json`` and returns it.

    ``min_se``: maximise the adoption criterion itself, ``gain - min_se * SE`` over the preset
    (:func:`gain_and_se`), instead of the train objective; it favours changes that help on
    every train sequence over ones that win on one."""
    import optuna

    only = class_inputs(inputs, cls)
    preset = None
    if min_se is not None:
        preset, _ = fold_objectives(cls, {"classes": [cls]}, only, labels, seqmap)
    start = time.perf_counter()

    def objective(trial):
        overrides = sample(trial, cls)
        try:
            if preset is None:
                res = score(overrides, only, labels, seqmap, (cls,))[cls]
            else:
                folds, res = fold_objectives(cls, overrides, only, labels, seqmap)
                gain, se = gain_and_se(folds, preset)
                trial.set_user_attr("gain", gain)
                trial.set_user_attr("se", se)
        except Exception as error:  # an invalid combination: record it and prune
            trial.set_user_attr("error", repr(error))
            raise optuna.TrialPruned() from None
        for key in ("sAMOTA", "MOTA", "IDS", "FP", "FN"):
            trial.set_user_attr(key, res[key])
        return objective_value(res) if preset is None else gain - min_se * se

    study = optuna.create_study(
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=seed),
        storage=f"sqlite:///{out_dir / f'{cls}.db'}",
        study_name=cls,
        load_if_exists=True,
    )
    if not study.trials:
        for params in [p for p in (preset_params(cls), START, AB3DMOT_LIKE, *warm) if p]:
            study.enqueue_trial({**START, **params}, skip_if_exists=True)
    study.optimize(objective, n_trials=trials, timeout=timeout)
    t = study.best_trial
    best = {
        "value": t.value,
        "params": t.params,
        "figures": t.user_attrs,
        "overrides": sample(optuna.trial.FixedTrial(t.params), cls),
        "trials": len(study.trials),
        "seconds": time.perf_counter() - start,
    }
    (out_dir / f"{cls}.json").write_text(json.dumps(best, indent=2, default=str))
    print(f"{cls}: best {t.value:.2f} {t.user_attrs} after {len(study.trials)} trials", flush=True)
    return best


def fold_objectives(cls, overrides, only, labels, seqmap) -> tuple[np.ndarray, dict]:
    """Objective of ``overrides`` for class ``cls`` on train, then on each leave-one-sequence-out
    fold: (1 + n_sequences,), and the train figures. ``only``: the class's inputs alone."""
    results, _ = track_split(tuned_config(overrides), only, None)
    folds = [seqmap] + [[x for x in seqmap if x != left] for left in seqmap]
    figures = [evaluate_class(labels, results, f, cls, 0.25, exact_means=True) for f in folds]
    return np.array([objective_value(f) for f in figures]), figures[0]


def jackknife_se(leave_one_out) -> float:
    """Jackknife standard error of a statistic from its (n,) leave-one-out values."""
    loo = np.asarray(leave_one_out, dtype=np.float64)
    n = loo.size
    return float(np.sqrt((n - 1) / n * ((loo - loo.mean()) ** 2).sum()))


def gain_and_se(candidate: np.ndarray, preset: np.ndarray) -> tuple[float, float]:
    """Train gain of a candidate over the preset (from :func:`fold_objectives` of each) and its
    jackknife standard error over the train sequences."""
    gain = candidate - preset
    return float(gain[0]), jackknife_se(gain[1:])


def jackknife_gain(cls, overrides, inputs, labels, seqmap) -> tuple[float, float]:
    """Train objective gain of ``overrides`` over the current kitti preset for class ``cls``,
    and its jackknife standard error over the train sequences (leave one sequence out)."""
    only = class_inputs(inputs, cls)
    preset, _ = fold_objectives(cls, {"classes": [cls]}, only, labels, seqmap)
    return gain_and_se(fold_objectives(cls, overrides, only, labels, seqmap)[0], preset)


def class_inputs(inputs, cls: str):
    """``inputs`` with the detections of class ``cls`` alone."""
    return [(s, n, d.take(d.obj_type == KITTI_TYPE[cls]), c) for s, n, d, c in inputs]


def merge(classes, inputs, labels, seqmap, out_dir: Path, trials_note: str, min_se: float):
    """Merge the per-class winners into one config (each per-class field keeps the preset's
    default and takes every class's own value); its train figures are recorded.

    A class takes its winner only when the winner's train gain over the current preset exceeds
    ``min_se`` jackknife standard errors (the train split holds few pedestrians and cyclists:
    smaller gains are noise); other classes keep their preset values (NMS is on for every
    class: one whose preset had it off gets threshold 1.0, which suppresses nothing)."""
    best = {c: json.loads((out_dir / f"{c}.json").read_text()) for c in classes}
    base = load_config("kitti").to_dict()
    merged: dict = {"classes": list(classes), **FIXED}
    adopted = {}
    for cls in classes:
        gain, se = jackknife_gain(cls, best[cls]["overrides"], inputs, labels, seqmap)
        adopted[cls] = {"gain": gain, "se": se, "adopted": gain > min_se * se}
        print(f"{cls}: train gain {gain:.2f} (jackknife SE {se:.2f})", flush=True)
        overrides = best[cls]["overrides"]
        if not adopted[cls]["adopted"]:  # the preset's values; its NMS as it acts now
            nms_config = load_config("kitti").preprocess.nms
            nms = nms_config.threshold.get(cls) if nms_config.enabled else 1.0
            overrides = {"preprocess.nms.threshold": {cls: nms}}
        for key, value in overrides.items():
            if isinstance(value, dict):
                if key not in merged:
                    old = base
                    for part in key.split("."):
                        old = old[part]
                    merged[key] = dict(old) if isinstance(old, dict) else {"default": old}
                merged[key].update(value)
    res = score(merged, inputs, labels, seqmap, classes)
    config = tuned_config(merged)
    summary = {
        "per_class": best,
        "adopted": adopted,
        "train_figures": res,
        "trials": trials_note,
        "config": config.to_dict(),
    }
    (out_dir / "merged.json").write_text(json.dumps(summary, indent=2, default=str))
    return config


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="../shared/data/kitti", help="KITTI data folder")
    parser.add_argument("--seqmap", default="splits/train.seqmap", help="relative to --data")
    parser.add_argument("--trials", type=int, default=100, help="trials per class")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per class")
    parser.add_argument("--classes", default=",".join(CLASSES))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out-dir", default="benchmarks/results/kitti_tune", help="studies here")
    parser.add_argument(
        "--merge", action="store_true", help="only merge the finished per-class studies"
    )
    parser.add_argument("--write-preset", default=None, help="write the tuned YAML here")
    parser.add_argument(
        "--min-se", type=float, default=2.0, help="adopt a class's winner above this many SE"
    )
    parser.add_argument(
        "--objective",
        choices=("train", "adoption"),
        default="train",
        help="maximise the train objective, or the adoption criterion gain - min_se * SE",
    )
    parser.add_argument(
        "--warm-start", default=None, help="folder of an earlier run: try its <class>.json first"
    )
    parser.add_argument(
        "--jackknife",
        default=None,
        metavar="JSON",
        help="only print, per class, the train gain and jackknife SE of these dotted overrides "
        'over the preset, e.g. \'{"lifecycle.punish_num": {"pedestrian": 2}}\'',
    )
    args = parser.parse_args()

    data = Path(args.data)
    if "val" in Path(args.seqmap).name:
        raise SystemExit("tuning on val is not allowed: use the train split")
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    inputs = load_split_inputs(data / "detections/pointrcnn", data / args.seqmap, data / "calib")
    seqmap = [(s, n) for s, n, _, _ in inputs]
    labels = {s: read_labels(data / "label_02" / f"{s}.txt") for s, _ in seqmap}
    classes = tuple(c for c in args.classes.split(",") if c)
    if args.jackknife:
        try:
            overrides = json.loads(args.jackknife)
        except json.JSONDecodeError as exc:
            raise SystemExit(f"--jackknife: not JSON ({exc})") from None
        if not isinstance(overrides, dict):
            raise SystemExit("--jackknife: expected a JSON object of dotted overrides")
        for cls in classes:
            gain, se = jackknife_gain(cls, {"classes": [cls], **overrides}, inputs, labels, seqmap)
            ratio = f", {gain / se:+.1f} SE" if se > 0 else ""
            print(f"{cls}: train gain {gain:+.2f} (jackknife SE {se:.2f}{ratio})", flush=True)
        return 0
    if not args.merge:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        for cls in classes:
            warm = []
            if args.warm_start and (Path(args.warm_start) / f"{cls}.json").is_file():
                warm = [json.loads((Path(args.warm_start) / f"{cls}.json").read_text())["params"]]
            tune_class(
                cls,
                inputs,
                labels,
                seqmap,
                args.trials,
                args.timeout,
                args.seed,
                out_dir,
                warm,
                min_se=args.min_se if args.objective == "adoption" else None,
            )
        return 0
    config = merge(classes, inputs, labels, seqmap, out_dir, f"{args.seqmap}", args.min_se)
    text = config_to_yaml(config)
    if args.write_preset:
        header = (
            "# KITTI tracking (PointRCNN detections), car / pedestrian / cyclist, 10 Hz: frame f\n"
            "# is stepped at f / 10 s. Ground-plane frame of the camera, no ego motion. Scores\n"
            "# are probabilities: the KITTI reader maps PointRCNN's logits through the sigmoid.\n"
            f"# Tuned by benchmarks/kitti_tune.py on {args.seqmap} only (objective sAMOTA +\n"
            "# MOTA at 3D IoU 0.25, each class on its own; see benchmarks/results/kitti_tune).\n"
        )
        Path(args.write_preset).write_text(header + text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
