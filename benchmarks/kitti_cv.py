"""Choose the KITTI preset by leave-one-sequence-out cross-validation on the train split only.

Written down before any val run of a candidate (issue 10, item 7); val is evaluated once,
afterwards, with the adopted configuration, by ``benchmarks/kitti_bench.py``.

**Reference.** Per class, the faithful AB3DMOT configuration (preset ``ab3dmot``; scores written
in the detector's scale, i.e. PointRCNN's logits, and the matched detection's 2D box). Nothing
in it was fitted, so its train figures are honest; the round-1 to round-5 ``kitti`` preset was
fitted to all ten train sequences, so its train figures are in-sample and it cannot enter a
cross-validated comparison (they are printed for context only).

**Procedure P** (one class at a time, on a set of train sequences): greedy coordinate search
from the reference over :data:`FACTORS`, few structural choices with round values, nothing
continuous fitted. Each step tries every single-factor change of the current configuration
(:func:`moves`) and takes the best when it raises the objective by more than
:data:`MARGIN` (0.25) points; at most :data:`MAX_STEPS` (4) steps. Objective: sAMOTA at 3D IoU
0.25 with the per-frame score column (``--scores frame``), evaluated with exact track means
(``exact_means=True``: tracking quality without the protocol's rounding lottery, which moves
train's few pedestrian and cyclist tracks by up to 30 points; see :mod:`easypoly.eval.kitti.mot`).

**Cross-validation.** For each train sequence k, P runs on the other nine (winner W_k) and
sequence k is tracked with W_k. The *CV gain* of a class: the objective of the ten held-out
sequences evaluated together (each tracked by its W_k) minus the reference's on the same ten;
its jackknife standard error: the same gain recomputed without each sequence in turn.

**Adoption rule.** For each class, P's configuration on all ten train sequences replaces the
reference when the CV gain minus its jackknife standard error is positive; otherwise the class
keeps the reference. The same figures with the protocol's rounding (``easypoly kitti eval``
default) are reported beside them, not used by the rule. (A first draft asked instead for
positive *swap* gains, all ten sequences with sequence k alone from W_k, in 70 % of the folds;
it was replaced before any val run, when the cyclist CV showed that a swap mixes incomparable
score scales, e.g. parallel-updated scores of one sequence beside the reference's detection
scores.)

Global settings cannot differ by class, so the search keeps them fixed: NMS on with a per-class
threshold (1.0: suppresses nothing), stage 2 on with a per-class threshold (-1: matches
nothing), AB3DMOT's life-cycle rules; the reference tracks exactly as preset ``ab3dmot``.
Tracking results are cached per configuration (one run over the ten sequences serves every
fold). One class per process, one process at a time (45, 28 and 15 minutes for car, pedestrian
and cyclist on one core)::

    python benchmarks/kitti_cv.py --classes car      # then pedestrian, cyclist
    python benchmarks/kitti_cv.py --reuse            # re-evaluate the recorded winners only
    python benchmarks/kitti_cv.py --merge            # the adopted states as one resolved config

The bundled ``kitti`` preset is the merged result written by hand as ``base: ab3dmot`` plus the
adopted differences (it tracks identically; ``--write-preset`` writes the resolved form).

**One pre-registered change** (``--check``), after the CV, without search: dotted config
overrides over each class's adopted state, taken by a class when its gain on all ten train
sequences minus the gain's jackknife SE is positive (exact means)::

    python benchmarks/kitti_cv.py --check '{"lifecycle.hits_tau": 1.3}'

The ``kitti`` preset takes it for car and pedestrian (``benchmarks/results/kitti_cv/check_*.json``).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import time
from pathlib import Path

from kitti_tune import jackknife_se

from easypoly.config import config_from_dict, config_to_yaml, load_config
from easypoly.datasets.kitti import read_labels
from easypoly.datasets.kitti.run import (
    detector_scale_scores,
    load_split_inputs,
    track_split,
)
from easypoly.eval.kitti.mot import evaluate_class

CLASSES = ("car", "pedestrian", "cyclist")
KITTI_TYPE = {"car": "Car", "pedestrian": "Pedestrian", "cyclist": "Cyclist"}
MARGIN = 0.25  # sAMOTA points a step must gain
MAX_STEPS = 4


def _ab3dmot_noise(scale: float) -> dict:
    """AB3DMOT's fixed filterpy noise (preset ``ab3dmot``) with Q scaled by ``scale``."""
    q = {"pos": 1.0, "vel": 1.0, "yaw": 1.0, "size": 1.0}
    return {
        "q_fixed": {k: v * scale for k, v in q.items()},
        "r_fixed": {"pos": 1.0, "yaw": 1.0, "size": 1.0},
        "p0_fixed": {"pos": 10.0, "vel": 1.0e6, "yaw": 10.0, "size": 10.0},
        "z_ref_offset": 0.5,
    }


#: motion options: (model, params); the models' own defaults where no params are given
MOTION = {
    "ab3dmot": ("cv_box", _ab3dmot_noise(1.0)),
    "ab3dmot_q0.1": ("cv_box", _ab3dmot_noise(0.1)),
    "ab3dmot_q0.01": ("cv_box", _ab3dmot_noise(0.01)),
    "cv_box": ("cv_box", {"z_ref_offset": 0.5}),
    "cv": ("cv", {}),
    "ca": ("ca", {}),
    "ctra": ("ctra", {}),
}
#: stage-1 (metric, largest cost): GIoU costs 1 - GIoU, IoU costs 1 - IoU, distances in m
GATES = [
    ("giou_3d", 1.0), ("giou_3d", 1.2), ("giou_3d", 1.4), ("giou_3d", 1.6),
    ("giou_bev", 1.2), ("giou_bev", 1.4), ("iou_3d", 0.9), ("iou_bev", 0.9),
    ("d_center_3d", 1.0), ("d_center_3d", 2.0), ("d_center_3d", 3.0),
]  # fmt: skip
#: every factor and its values; the first value is not necessarily the reference's
FACTORS: dict[str, list] = {
    "score_out": ["detector", "tracker"],
    "box2d": ["detection", "projected"],
    "motion": list(MOTION),
    "matcher": ["dto", "hungarian", "greedy"],
    "gate": GATES,
    "stage2": [None, ("giou_bev", 1.6), ("d_center_3d", 3.0)],
    "min_hit": [1, 2, 3],
    "max_age": [2, 3, 4, 6, 10],
    "punish_num": [0, 1, 2, 3],
    "score_update": ["detection", "parallel", "multiply"],
    "decay": [1.0, 0.9, 0.7, 0.5],
    "score_threshold": [None, 0.5, 0.731, 0.881],  # probabilities: logits 0, 1, 2
    "nms": [1.0, 0.5, 0.1],  # BEV IoU above which a lower-scored box is suppressed
}
#: AB3DMOT's configuration per class (preset ``ab3dmot``) in the terms of :data:`FACTORS`
REFERENCE = {
    c: {
        "score_out": "detector", "box2d": "detection", "motion": "ab3dmot",
        "matcher": m, "gate": g, "stage2": None, "min_hit": h, "max_age": a,
        "punish_num": a - 1, "score_update": "detection", "decay": 1.0,
        "score_threshold": None, "nms": 1.0,
    }
    for c, m, g, h, a in (
        ("car", "dto", ("giou_3d", 1.2), 3, 2),
        ("pedestrian", "greedy", ("giou_3d", 1.4), 1, 4),
        ("cyclist", "dto", ("d_center_3d", 2.0), 3, 4),
    )
}  # fmt: skip


def _key(state: dict) -> str:
    return json.dumps({k: state[k] for k in FACTORS}, sort_keys=True)


def moves(state: dict) -> list[tuple[str, object, dict]]:
    """Every single-factor change of ``state``: (factor, value, new state)."""
    out = []
    for factor, values in FACTORS.items():
        for value in values:
            if _same(value, state[factor]):
                continue
            out.append((factor, value, {**state, factor: value}))
    return out


def _same(a, b) -> bool:
    return json.dumps(a) == json.dumps(b)


def config_data(states: dict[str, dict]) -> dict:
    """Nested config data (preset ``ab3dmot`` overridden) for per-class ``states``."""
    data = copy.deepcopy(load_config("ab3dmot").to_dict())
    classes = list(states)
    data["classes"] = classes
    pre, assoc, life = data["preprocess"], data["association"], data["lifecycle"]
    pre["score_threshold"] = {"default": -math.inf}
    pre["nms"].update(enabled=True, metric={"default": "iou_bev"}, threshold={"default": 1.0})
    assoc["stage2"].update(
        enabled=True,
        metric={"default": "giou_bev"},
        threshold={"default": -1.0},
        matcher=None,
        gate_distance=1.0e6,
    )
    data["motion"]["model"] = {"default": "cv_box"}
    data["motion"]["params"] = {"default": {}}
    for key in ("min_hit", "punish_num", "score_update"):
        life[key] = {"default": life[key]} if not isinstance(life[key], dict) else life[key]
    if not isinstance(assoc["matcher"], dict):
        assoc["matcher"] = {"default": assoc["matcher"]}
    for c, s in states.items():
        model, params = MOTION[s["motion"]]
        data["motion"]["model"][c] = model
        data["motion"]["params"][c] = copy.deepcopy(params)
        assoc["matcher"][c] = s["matcher"]
        assoc["stage1"]["metric"][c], assoc["stage1"]["threshold"][c] = s["gate"]
        if s["stage2"] is not None:
            assoc["stage2"]["metric"][c], assoc["stage2"]["threshold"][c] = s["stage2"]
        life["min_hit"][c] = s["min_hit"]
        life["max_age"][c] = s["max_age"]
        life["punish_num"][c] = s["punish_num"]
        life["score_update"][c] = s["score_update"]
        life["score_predict"]["decay"][c] = s["decay"]
        if s["score_threshold"] is not None:
            pre["score_threshold"][c] = s["score_threshold"]
        pre["nms"]["threshold"][c] = s["nms"]
    return data


class Runner:
    """Tracks train with one class's configurations (cached) and evaluates subsets of it."""

    def __init__(self, data: Path, seqmap: str, cls: str):
        inputs = load_split_inputs(data / "detections/pointrcnn", data / seqmap, data / "calib")
        self.score_scale, self.score_pairs = inputs.score_scale, inputs.score_pairs
        self.inputs = [
            (s, n, d.take(d.obj_type == KITTI_TYPE[cls]), c) for s, n, d, c in inputs
        ]  # fmt: skip
        self.seqmap = [(s, n) for s, n, _, _ in inputs]
        self.labels = {s: read_labels(data / "label_02" / f"{s}.txt") for s, _ in self.seqmap}
        self.cls = cls
        self.cache: dict[str, dict] = {}
        self.track_seconds = 0.0
        self.evals = 0

    def results(self, state: dict, overrides: dict | None = None) -> dict:
        """{sequence: rows as written} of ``state`` (tracked once), with dotted config
        ``overrides`` (e.g. ``{"lifecycle.hits_tau": 1.3}``) on top."""
        key = _key(state) + json.dumps(overrides or {}, sort_keys=True)
        if key not in self.cache:
            data = config_data({self.cls: state})
            for dotted, value in (overrides or {}).items():
                *path, last = dotted.split(".")
                node = data
                for part in path:
                    node = node[part]
                node[last] = value
            config = config_from_dict(data)
            start = time.perf_counter()
            res, _ = track_split(config, self.inputs, None, box2d=state["box2d"])
            self.track_seconds += time.perf_counter() - start
            if state["score_out"] == "detector":
                res = {
                    s: detector_scale_scores(r, self.score_scale, self.score_pairs[s])
                    for s, r in res.items()
                }
            self.cache[key] = res
        return self.cache[key]

    def figures(self, results: dict, seqs: list[str], exact: bool = True) -> dict:
        self.evals += 1
        seqmap = [(s, n) for s, n in self.seqmap if s in seqs]
        return evaluate_class(self.labels, results, seqmap, self.cls, 0.25, exact_means=exact)

    def objective(self, state: dict, seqs: list[str]) -> float:
        return 100.0 * self.figures(self.results(state), seqs)["sAMOTA"]


def procedure(runner: Runner, seqs: list[str], log=print) -> tuple[dict, list[dict]]:
    """P on ``seqs``: greedy coordinate search from the reference; (winner, steps taken)."""
    state = dict(REFERENCE[runner.cls])
    value = runner.objective(state, seqs)
    steps = [{"factor": None, "value": None, "objective": value}]
    for _ in range(MAX_STEPS):
        best = None
        for factor, new_value, new in moves(state):
            v = runner.objective(new, seqs)
            if best is None or v > best[0]:
                best = (v, factor, new_value, new)
        if best is None or best[0] <= value + MARGIN:
            break
        value, state = best[0], best[3]
        steps.append({"factor": best[1], "value": best[2], "objective": value})
        log(f"    step {len(steps) - 1}: {best[1]} = {best[2]} -> {value:.2f}")
    return state, steps


def cross_validate(runner: Runner, log=print, done: dict | None = None) -> dict:
    """Leave-one-sequence-out CV of :func:`procedure` and the adoption rule, one class.
    ``done``: an earlier result of this function, whose winners are re-evaluated (no search)."""
    seqs = [s for s, _ in runner.seqmap]
    if done is None:
        folds = []
        for left in seqs:
            log(f"  fold without {left}")
            winner, steps = procedure(runner, [s for s in seqs if s != left], log)
            folds.append({"held_out": left, "winner": winner, "steps": steps})
        log("  all ten sequences")
        final, final_steps = procedure(runner, seqs, log)
    else:
        folds, final, final_steps = done["folds"], done["final"], done["final_steps"]
        for f in [*folds, {"winner": final}]:
            for k in ("gate", "stage2"):
                f["winner"][k] = tuple(f["winner"][k]) if f["winner"][k] is not None else None
    reference = runner.results(REFERENCE[runner.cls])
    held_out = {f["held_out"]: runner.results(f["winner"])[f["held_out"]] for f in folds}
    out: dict = {"class": runner.cls, "folds": folds, "final": final, "final_steps": final_steps}
    for name, exact in (("exact", True), ("protocol", False)):
        ref = runner.figures(reference, seqs, exact)
        cv = runner.figures(held_out, seqs, exact)
        gain = 100.0 * (cv["sAMOTA"] - ref["sAMOTA"])
        loo = []  # the pooled gain without each sequence in turn
        for left in seqs:
            rest = [s for s in seqs if s != left]
            g = runner.figures(held_out, rest, exact)["sAMOTA"]
            loo.append(100.0 * (g - runner.figures(reference, rest, exact)["sAMOTA"]))
        final_fig = runner.figures(runner.results(final), seqs, exact)
        out[name] = {
            "reference": _short(ref),
            "cv": _short(cv),
            "cv_gain": gain,
            "jackknife_se": jackknife_se(loo),
            "gain_without": dict(zip(seqs, loo, strict=True)),
            "final_in_sample": _short(final_fig),
        }
    # the output choices of the adopted-if-adopted configuration, on all ten (in-sample)
    out["output_choices"] = {}
    for base_name, base in (("reference", REFERENCE[runner.cls]), ("final", final)):
        for factor in ("score_out", "box2d"):
            for value in FACTORS[factor]:
                state = {**base, factor: value}
                res = runner.results(state)
                out["output_choices"][f"{base_name} {factor}={value}"] = {
                    name: _short(runner.figures(res, seqs, exact))
                    for name, exact in (("exact", True), ("protocol", False))
                }
    ex = out["exact"]
    changed = _key(final) != _key(REFERENCE[runner.cls])
    adopt = changed and ex["cv_gain"] - ex["jackknife_se"] > 0
    out["rule"] = {
        "cv_gain": ex["cv_gain"],
        "jackknife_se": ex["jackknife_se"],
        "final_differs": changed,
        "adopted": bool(adopt),
    }
    out["adopted_state"] = final if adopt else REFERENCE[runner.cls]
    out["configs_tracked"] = len(runner.cache)
    out["evaluations"] = runner.evals
    out["track_seconds"] = runner.track_seconds
    return out


def check_change(runner: Runner, state: dict, overrides: dict) -> dict:
    """One pre-registered change (dotted config ``overrides``) over ``state``, no search: its
    gain on all train sequences and the gain's jackknife SE (exact means and with the
    protocol's rounding), and whether the rule takes it (exact gain - SE > 0)."""
    seqs = [s for s, _ in runner.seqmap]
    base, cand = runner.results(state), runner.results(state, overrides)
    out: dict = {"class": runner.cls, "state": state, "overrides": overrides}
    for name, exact in (("exact", True), ("protocol", False)):

        def gain(subset: list[str], exact: bool = exact) -> float:
            new, old = runner.figures(cand, subset, exact), runner.figures(base, subset, exact)
            return 100.0 * (new["sAMOTA"] - old["sAMOTA"])

        loo = [gain([s for s in seqs if s != left]) for left in seqs]
        out[name] = {
            "gain": gain(seqs),
            "jackknife_se": jackknife_se(loo),
            "with_change": _short(runner.figures(cand, seqs, exact)),
        }
    out["adopted"] = bool(out["exact"]["gain"] - out["exact"]["jackknife_se"] > 0)
    return out


def _short(fig: dict) -> dict:
    """sAMOTA, MOTA in percent; IDS, FP, FN."""
    return {
        "sAMOTA": 100.0 * fig["sAMOTA"],
        "MOTA": 100.0 * fig["MOTA"],
        **{k: int(fig[k]) for k in ("IDS", "FP", "FN")},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="../shared/data/kitti", help="KITTI data folder")
    parser.add_argument("--seqmap", default="splits/train.seqmap", help="relative to --data")
    parser.add_argument("--classes", default=",".join(CLASSES))
    parser.add_argument("--out-dir", default="benchmarks/results/kitti_cv")
    parser.add_argument("--merge", action="store_true", help="only merge <out-dir>/<class>.json")
    parser.add_argument(
        "--reuse",
        action="store_true",
        help="re-evaluate the winners recorded in <out-dir>/<class>.json (no search)",
    )
    parser.add_argument("--write-preset", default=None, help="write the merged preset here")
    parser.add_argument(
        "--check",
        default=None,
        help="JSON dotted config overrides: one pre-registered change over each class's "
        "adopted state, no search (writes <out-dir>/check_<class>.json)",
    )
    args = parser.parse_args()
    if "val" in Path(args.seqmap).name:
        raise SystemExit("cross-validation on val is not allowed: use the train split")
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    classes = [c for c in args.classes.split(",") if c]
    if args.merge:
        return merge(out_dir, classes, args.write_preset)
    if args.check:
        return check(Path(args.data), args.seqmap, out_dir, classes, json.loads(args.check))
    for cls in classes:
        start = time.perf_counter()
        print(f"{cls}:", flush=True)
        runner = Runner(Path(args.data), args.seqmap, cls)
        path = out_dir / f"{cls}.json"
        done = json.loads(path.read_text()) if args.reuse and path.is_file() else None
        res = cross_validate(runner, log=lambda m: print(m, flush=True), done=done)
        res["seconds"] = time.perf_counter() - start
        keys = ("configs_tracked", "evaluations", "track_seconds", "seconds")
        res["search"] = (
            done.get("search", {k: done[k] for k in keys}) if done else {k: res[k] for k in keys}
        )
        path.write_text(json.dumps(res, indent=2))
        r, ex, pr = res["rule"], res["exact"], res["protocol"]
        print(
            f"{cls}: reference {ex['reference']['sAMOTA']:.2f}, CV {ex['cv']['sAMOTA']:.2f} "
            f"(gain {r['cv_gain']:+.2f}, jackknife SE {r['jackknife_se']:.2f}; with the "
            f"rounding {pr['cv_gain']:+.2f}, SE {pr['jackknife_se']:.2f}), adopted "
            f"{r['adopted']}; {res['configs_tracked']} configurations, {res['seconds']:.0f} s",
            flush=True,
        )
    return 0


def _adopted_state(out_dir: Path, cls: str) -> dict:
    state = json.loads((out_dir / f"{cls}.json").read_text())["adopted_state"]
    for k in ("gate", "stage2"):
        state[k] = tuple(state[k]) if state[k] is not None else None
    return state


def check(data: Path, seqmap: str, out_dir: Path, classes: list[str], overrides: dict) -> int:
    """:func:`check_change` of ``overrides`` for each class, printed and written."""
    for cls in classes:
        res = check_change(Runner(data, seqmap, cls), _adopted_state(out_dir, cls), overrides)
        (out_dir / f"check_{cls}.json").write_text(json.dumps(res, indent=2))
        ex, pr = res["exact"], res["protocol"]
        print(
            f"{cls}: gain {ex['gain']:+.2f} (jackknife SE {ex['jackknife_se']:.2f}; with the "
            f"rounding {pr['gain']:+.2f}, SE {pr['jackknife_se']:.2f}) -> sAMOTA "
            f"{ex['with_change']['sAMOTA']:.2f}; adopted {res['adopted']}",
            flush=True,
        )
    return 0


def merge(out_dir: Path, classes: list[str], write_preset: str | None) -> int:
    """The preset from the per-class adopted states (``<out_dir>/<class>.json``)."""
    states = {c: _adopted_state(out_dir, c) for c in classes}
    config = config_from_dict(config_data(states))
    text = config_to_yaml(config)
    summary = {"states": states, "config": config.to_dict()}
    (out_dir / "merged.json").write_text(json.dumps(summary, indent=2))
    if write_preset:
        Path(write_preset).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
