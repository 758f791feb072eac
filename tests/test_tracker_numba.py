"""The tracker gives the same tracks with and without numba (EASYPOLY_DISABLE_NUMBA)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np

SCRIPT = """
import pickle, sys
sys.path.insert(0, {tests_dir!r})
from scenes import make_scene
from easypoly.config import load_config
from easypoly.pipeline.scene import run_scene
out = [run_scene(load_config(p), make_scene(f"s{{i}}", seed=i, frames=20, objects=10))
       for p in ("easypoly", "fastpoly") for i in range(2)]
sys.stdout.buffer.write(pickle.dumps([[(t.ids, t.boxes.box7(), t.boxes.velocity, t.boxes.score)
                                       for t in r.tracks] for r in out]))
"""


def run(disable: bool) -> list:
    env = {k: v for k, v in os.environ.items() if k != "EASYPOLY_DISABLE_NUMBA"}
    if disable:
        env["EASYPOLY_DISABLE_NUMBA"] = "1"
    code = SCRIPT.format(tests_dir=str(Path(__file__).resolve().parent))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, check=True)
    return pickle.loads(done.stdout)


def test_numba_and_numpy_paths_give_the_same_tracks():
    with_numba, without = run(False), run(True)
    for scene_a, scene_b in zip(with_numba, without, strict=True):
        for (ids_a, *arrays_a), (ids_b, *arrays_b) in zip(scene_a, scene_b, strict=True):
            np.testing.assert_array_equal(ids_a, ids_b)
            for a, b in zip(arrays_a, arrays_b, strict=True):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
