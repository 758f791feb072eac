"""Golden outputs: one sha256 per output file of the command line, to freeze behaviour.

    python benchmarks/golden_outputs.py --out runs/golden > runs/golden_before.txt
    python benchmarks/golden_outputs.py --out runs/golden --compare runs/golden_before.txt

``--src OTHER/src`` runs another tree's code (e.g. a copy of the code before a change), so that
a change can be checked while other files of the working tree are being edited. Runs, each as
its own ``python -m easypoly.cli`` process (``--jobs`` at a time, every run serial inside,
``--workers 1``, BLAS on one thread), in an emptied ``--out``:

* ``easypoly simulate``: world A (4 scenes, seed 0, centerpoint detector) and world B
  (3 scenes, seed 7, kitti detector, density 1.5); every file of both dataroots.
* ``easypoly track`` + ``easypoly eval`` (the fast evaluator) on world A for each preset
  (easypoly, fastpoly, ab3dmot, kitti), online and ``--offline``; easypoly with each other
  matcher (hungarian, greedy, mnn) and with per-class matchers; easypoly and fastpoly with
  numba off (``EASYPOLY_DISABLE_NUMBA``, tracks only); easypoly and fastpoly on world B.
  Submission, resolved config and metrics JSON.
* With the KITTI data (``--kitti``, skipped with a note where absent), on ``--sequences``:
  ``easypoly kitti track`` + ``kitti eval --out-metrics`` for kitti, ab3dmot, easypoly and
  fastpoly, online and offline, plus kitti with ``--box2d projected --score-out tracker
  --scores track`` and kitti with numba off (tracks only); ``easypoly kitti to-nuscenes`` (all
  three levels) and easypoly and fastpoly tracked and evaluated on its ``hard`` level.

Prints ``sha256  path`` (path relative to ``--out``), sorted by path. Before hashing, the
``eval_time`` of the nuScenes metrics files (a duration) is blanked, and of the runs without
numba only the discrete part is kept (per sample the tracking ids and classes, per KITTI row
frame, id and type): the numpy paths' floats change in their last bits with the memory
addresses of their arrays (the same code after allocating a few unrelated arrays first gives
other last bits), so those bytes are not a property of the code; the tests compare the numpy
and numba paths to a tolerance. With ``--compare FILE`` it prints the paths whose hashes
differ from FILE's (or are missing on either side) and exits with status 1 if any do.
Runtime: about 1.5 minutes on 2 idle cores.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

KITTI_PRESETS = ("kitti", "ab3dmot", "easypoly", "fastpoly")
NUSCENES_PRESETS = ("easypoly", "fastpoly", "ab3dmot", "kitti")
NO_NUMBA = {"EASYPOLY_DISABLE_NUMBA": "1"}


#: Folder the commands run in (``--out``, set by :func:`main`); their output paths are relative
#: to it (``Path(".")``), because the KITTI export writes its seqmap's path into its files.
OUT = Path.cwd()
#: Environment of every command (``--src`` prepends a source tree to ``PYTHONPATH``). BLAS on
#: one thread: multi-threaded OpenBLAS changes the last bit of some numpy-path matrix products
#: from run to run under load (seen in fastpoly without numba).
BASE_ENV = {
    **os.environ,
    "EASYPOLY_PROGRESS": "0",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
}


def easypoly(args: Sequence[str], env: dict[str, str] | None = None) -> None:
    """Run ``easypoly ARGS`` in a fresh interpreter; raise with its stderr when it fails."""
    cmd = [sys.executable, "-m", "easypoly.cli", "-q", *map(str, args)]
    done = subprocess.run(
        cmd, capture_output=True, text=True, env={**BASE_ENV, **(env or {})}, cwd=OUT
    )
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")


def nuscenes_chains(out: Path, world: str, version: str, split: str) -> list[list]:
    """Track + eval chains on a simulated (or exported) world: ``[(args, env), ...]`` each."""
    data = ["--dataroot", out / world, "--version", version, "--split", split]
    runs: list[tuple[str, list[str], dict[str, str] | None]] = []
    if world == "world_a":
        for preset in NUSCENES_PRESETS:
            runs.append((preset, ["--config", preset], None))
            runs.append((f"{preset}_offline", ["--config", preset, "--offline"], None))
        for matcher in ("hungarian", "greedy", "mnn"):
            runs.append((f"easypoly_{matcher}", ["--set", f"association.matcher={matcher}"], None))
        per_class = (
            "association.matcher={default: dto, car: greedy, pedestrian: mnn, bus: hungarian}"
        )
        runs.append(("easypoly_per_class_matchers", ["--set", per_class], None))
        runs.append(("easypoly_no_numba", ["--config", "easypoly"], NO_NUMBA))
        runs.append(("fastpoly_no_numba", ["--config", "fastpoly"], NO_NUMBA))
    else:
        runs.append(("easypoly", ["--config", "easypoly"], None))
        runs.append(("fastpoly", ["--config", "fastpoly"], None))
    detections = {"world_a": "detections.json", "world_b": "detections.json"}.get(
        world, "detections_hard.json"
    )
    chains = []
    for name, extra, env in runs:
        tracks = out / f"{world}_tracks" / f"{name}.json"
        metrics = out / f"{world}_tracks" / f"{name}.metrics.json"
        track = ["track", *data, "--detections", out / world / detections, "--out", tracks]
        track += ["--workers", "1", "--quiet", *extra]
        evaluate = ["eval", *data, "--results", tracks, "--out-metrics", metrics]
        chains.append([(track, env)] if env is NO_NUMBA else [(track, env), (evaluate, env)])
    return chains


def kitti_chains(out: Path, kitti: Path) -> list[list]:
    """KITTI track + eval chains on the seqmap ``out / seqmap.txt``."""
    seqmap = out / "seqmap.txt"
    runs: list[tuple[str, list[str], dict[str, str] | None]] = []
    for preset in KITTI_PRESETS:
        runs.append((preset, ["--config", preset], None))
        runs.append((f"{preset}_offline", ["--config", preset, "--offline"], None))
    variant = ["--box2d", "projected", "--score-out", "tracker", "--scores", "track"]
    runs.append(("kitti_projected_tracker_track", ["--config", "kitti", *variant], None))
    runs.append(("kitti_no_numba", ["--config", "kitti"], NO_NUMBA))
    chains = []
    for name, extra, env in runs:
        results = out / "kitti_results" / name
        track = ["kitti", "track", "--detections", kitti / "detections" / "pointrcnn"]
        track += ["--seqmap", seqmap, "--calib", kitti / "calib", "--out", results]
        track += ["--quiet", *extra]
        evaluate = ["kitti", "eval", "--labels", kitti / "label_02", "--results", results]
        evaluate += ["--seqmap", seqmap, "--out-metrics", out / "kitti_results" / f"{name}.json"]
        chains.append([(track, env)] if env is NO_NUMBA else [(track, env), (evaluate, env)])
    return chains


def run_chains(chains: list[list], jobs: int) -> None:
    """Run each chain's commands in order, ``jobs`` chains at a time."""

    def chain(steps):
        for args, env in steps:
            easypoly(args, env)

    with ThreadPoolExecutor(jobs) as pool:
        list(pool.map(chain, chains))


def write_seqmap(kitti: Path, sequences: Sequence[str], path: Path) -> None:
    """The lines of ``all.seqmap`` for ``sequences``, in their order."""
    rows = {
        line.split()[0]: line for line in (kitti / "splits" / "all.seqmap").read_text().splitlines()
    }
    path.write_text("".join(rows[s] + "\n" for s in sequences))


def file_bytes(path: Path) -> bytes:
    """The bytes that are hashed: the file's, except for nuScenes metrics JSON, whose
    ``eval_time`` (seconds the evaluation took) is blanked first, and the tracks of the runs
    without numba, of which only the discrete part is hashed (see the module docstring): per
    sample the tracking ids and classes, per KITTI row the frame, id and type."""
    data = path.read_bytes()
    if path.name.endswith(".metrics.json"):
        data = re.sub(rb'"eval_time": [0-9.e+-]+', b'"eval_time": null', data)
    elif "_no_numba" in path.as_posix() and path.suffix == ".json":
        results = json.loads(data)["results"]
        ids = {k: [(b["tracking_id"], b["tracking_name"]) for b in v] for k, v in results.items()}
        data = json.dumps(ids, sort_keys=True).encode()
    elif "_no_numba" in path.as_posix() and path.suffix == ".txt":
        data = b"\n".join(b" ".join(line.split()[:3]) for line in data.splitlines())
    return data


def hashes(out: Path) -> dict[str, str]:
    """sha256 of every file under ``out`` (:func:`file_bytes`) by its relative POSIX path."""
    return {
        p.relative_to(out).as_posix(): hashlib.sha256(file_bytes(p)).hexdigest()
        for p in sorted(out.rglob("*"))
        if p.is_file()
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/golden"), help="emptied first")
    parser.add_argument("--kitti", type=Path, default=Path("../shared/data/kitti"))
    parser.add_argument("--sequences", nargs="+", default=["0006", "0010", "0016"])
    parser.add_argument("--jobs", type=int, default=2, help="commands run at the same time")
    parser.add_argument("--compare", type=Path, default=None, help="hash file to compare with")
    parser.add_argument(
        "--src",
        type=Path,
        default=None,
        help="import easypoly from this folder (another tree's src)",
    )
    args = parser.parse_args(argv)
    if args.src is not None:
        if not (args.src / "easypoly" / "__init__.py").is_file():
            parser.error(f"--src {args.src}: no easypoly package there")
        path = [str(args.src.resolve()), *filter(None, [os.environ.get("PYTHONPATH")])]
        BASE_ENV["PYTHONPATH"] = os.pathsep.join(path)
    global OUT
    OUT = args.out.resolve()
    if OUT.exists():
        shutil.rmtree(OUT)
    OUT.mkdir(parents=True)
    out = Path(".")
    easypoly(["simulate", "--out", out / "world_a", "--scenes", "4", "--seed", "0"])
    easypoly(["simulate", "--out", out / "world_b", "--scenes", "3", "--seed", "7",
              "--detector", "kitti", "--density", "1.5"])  # fmt: skip
    chains = nuscenes_chains(out, "world_a", "v1.0-synth", "synth_val")
    chains += nuscenes_chains(out, "world_b", "v1.0-synth", "synth_val")
    kitti = args.kitti.resolve()
    if (kitti / "label_02").is_dir():
        write_seqmap(kitti, args.sequences, OUT / "seqmap.txt")
        chains += kitti_chains(out, kitti)
        easypoly(["kitti", "to-nuscenes", "--labels", kitti / "label_02",
                  "--detections", kitti / "detections" / "pointrcnn",
                  "--seqmap", out / "seqmap.txt", "--out", out / "kitti_nus"])  # fmt: skip
        stem = "kitti_seqmap"
        chains += nuscenes_chains(out, "kitti_nus", "v1.0-kitti", stem)
    else:
        print(f"note: no KITTI data at {kitti}; its outputs are left out", file=sys.stderr)
    run_chains(chains, args.jobs)
    got = hashes(OUT)
    for path, digest in got.items():
        print(f"{digest}  {path}")
    if args.compare is None:
        return 0
    want = {}
    for line in args.compare.read_text().splitlines():
        digest, path = line.split(maxsplit=1)
        want[path] = digest
    differ = sorted(p for p in set(got) | set(want) if got.get(p) != want.get(p))
    for path in differ:
        print(f"DIFFERS: {path} ({want.get(path, 'missing')} -> {got.get(path, 'missing')})",
              file=sys.stderr)  # fmt: skip
    print(f"{len(got) - len(set(differ) & set(got))} of {len(want)} hashes identical, "
          f"{len(differ)} differ", file=sys.stderr)  # fmt: skip
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
