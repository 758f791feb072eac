"""Speed of the fast nuScenes tracking evaluator, against the official devkit.

Simulates worlds of several sizes (``easypoly.sim``, 40 samples per scene), writes a
tracker-like submission for each (perturbed ground truth: gaps, id switches, jitter, false
positives, duplicates, wrong classes, empty samples), and times ``evaluate_fast``: one warm-up
call (numba compilation or cache load, reported apart), then the median of ``--repeats`` calls,
wall-clock and process CPU time (the CPU figure is the one to trust on a shared machine). The
devkit runs once, on the ``--devkit-scenes`` world (it takes minutes); its figures are compared
with the fast ones.

    python benchmarks/eval_speed.py --scenes 5 10 20 40 --devkit-scenes 20
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from pathlib import Path


def _world(root: Path, scenes: int, samples: int, seed: int):
    from easypoly.sim import DEFAULT_SPLIT, DEFAULT_VERSION, World, simulate_world
    from easypoly.sim.perturb import write_perturbed_submission

    out = root / f"world_{scenes}x{samples}_s{seed}"
    world = World(out, DEFAULT_VERSION, DEFAULT_SPLIT, out / "detections.json")
    if not (out / DEFAULT_VERSION / "splits.json").exists():
        world = simulate_world(out, scenes=scenes, samples=samples, seed=seed)
    results = out / "tracks_perturbed.json"
    if not results.exists():
        write_perturbed_submission(results, out, world.version, world.split, seed=seed)
    return world, results


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def _max_difference(a: dict, b: dict) -> float:
    worst = 0.0
    for metric, per_class in b["label_metrics"].items():
        for cls, value in [*per_class.items(), ("all", b[metric])]:
            mine = a[metric] if cls == "all" else a["label_metrics"][metric][cls]
            if math.isnan(value) != math.isnan(mine):
                return math.inf
            if not math.isnan(value):
                worst = max(worst, abs(value - mine))
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, nargs="+", default=[5, 10, 20, 40])
    parser.add_argument("--samples", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--devkit-scenes", type=int, default=20, help="world the devkit runs on once (0: none)"
    )
    parser.add_argument("--workdir", type=Path, default=None, help="keep the worlds here")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = parser.parse_args(argv)

    from easypoly import _numba
    from easypoly.eval.nuscenes.fast import evaluate_fast

    with tempfile.TemporaryDirectory(prefix="easypoly-eval-speed-") as tmp:
        root = args.workdir or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        rows = []
        print(f"numba: {'on' if _numba.enabled() else 'off'}")
        print(
            f"{'scenes':>6} {'GT boxes':>9} {'results':>8} {'wall s':>8} {'CPU s':>7} "
            f"{'CPU ms/scene':>12}"
        )
        summaries = {}
        for scenes in args.scenes:
            world, results = _world(root, scenes, args.samples, args.seed)
            _, warm_wall, _ = _timed(
                lambda w=world, r=results: evaluate_fast(w.dataroot, w.version, w.split, r)
            )
            walls, cpus = [], []
            for _ in range(args.repeats):
                summary, wall, cpu = _timed(
                    lambda w=world, r=results: evaluate_fast(w.dataroot, w.version, w.split, r)
                )
                walls.append(wall)
                cpus.append(cpu)
            summaries[scenes] = (world, results, summary)
            n_results = sum(len(v) for v in json.loads(results.read_text())["results"].values())
            n_gt = int(sum(v for v in summary["label_metrics"]["gt"].values() if v == v))
            row = {
                "scenes": scenes,
                "gt_boxes": n_gt,
                "result_boxes": n_results,
                "wall_median_s": statistics.median(walls),
                "cpu_median_s": statistics.median(cpus),
                "first_call_wall_s": warm_wall,
            }
            rows.append(row)
            print(
                f"{scenes:>6} {n_gt:>9} {n_results:>8} {row['wall_median_s']:>8.3f} "
                f"{row['cpu_median_s']:>7.3f} {1000 * row['cpu_median_s'] / scenes:>12.1f}"
            )
        report = {"fast": rows, "compile_seconds": dict(_numba.compile_seconds)}
        if args.devkit_scenes:
            from easypoly.eval.nuscenes.official import evaluate_official

            if args.devkit_scenes not in summaries:
                world, results = _world(root, args.devkit_scenes, args.samples, args.seed)
                fast = evaluate_fast(world.dataroot, world.version, world.split, results)
                summaries[args.devkit_scenes] = (world, results, fast)
            world, results, fast = summaries[args.devkit_scenes]
            official, wall, cpu = _timed(
                lambda: evaluate_official(
                    world.dataroot, world.version, world.split, results, root / "devkit"
                )
            )
            row = next((r for r in rows if r["scenes"] == args.devkit_scenes), None)
            report["devkit"] = {
                "scenes": args.devkit_scenes,
                "wall_s": wall,
                "cpu_s": cpu,
                "max_abs_difference": _max_difference(fast, official),
            }
            print(
                f"devkit, {args.devkit_scenes} scenes: wall {wall:.1f} s, CPU {cpu:.1f} s; "
                f"largest difference to the fast figures {_max_difference(fast, official):.2e}"
            )
            if row is not None:
                report["speedup_wall"] = wall / row["wall_median_s"]
                report["speedup_cpu"] = cpu / row["cpu_median_s"]
                print(
                    f"speed-up: {report['speedup_wall']:.0f}x wall, "
                    f"{report['speedup_cpu']:.0f}x CPU"
                )
        if args.json:
            args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
