"""A small synthetic world and a tracker-like submission with every kind of error, shared by the
picture tests."""

from __future__ import annotations

import pytest

from easypoly.sim import simulate_world
from easypoly.sim.perturb import Perturbation, write_perturbed_submission

#: Misses (drops, gaps the evaluator interpolates), switches, jitter and false positives.
ERRORS = Perturbation(drop=0.15, new_id=0.05, swap=0.03, jitter=0.6, false_positives=2.0)


@pytest.fixture(scope="session")
def world(tmp_path_factory):
    out = tmp_path_factory.mktemp("viz_world")
    w = simulate_world(out / "world", scenes=2, samples=12, seed=5)
    results = out / "tracks.json"
    write_perturbed_submission(results, w.dataroot, w.version, w.split, seed=3, perturbation=ERRORS)
    return w, results
