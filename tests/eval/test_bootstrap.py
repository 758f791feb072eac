"""Scene bootstrap of the nuScenes metrics: resampled splits score as real splits of those scenes,
and the paired comparison is exact on identical inputs and antisymmetric."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from easypoly.errors import InputWarning
from easypoly.eval.bootstrap import paired_bootstrap, resample_scenes
from easypoly.eval.nuscenes.fast import evaluate_fast, metrics_from_prepared
from easypoly.eval.nuscenes.fast_data import prepare
from easypoly.sim import simulate_world
from easypoly.sim.perturb import Perturbation, perturbed_submission

MILD = Perturbation(jitter=0.3, drop=0.1, false_positives=1.0)
HARSH = Perturbation(jitter=0.8, drop=0.3, new_id=0.1, false_positives=4.0, duplicate=0.3)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    out = tmp_path_factory.mktemp("bootstrap_world")
    w = simulate_world(out, scenes=4, samples=10, seed=3, density=0.6)
    paths = {}
    for name, p in (("mild", MILD), ("harsh", HARSH)):
        paths[name] = out / f"{name}.json"
        sub = perturbed_submission(w.dataroot, w.version, w.split, seed=1, perturbation=p)
        paths[name].write_text(json.dumps(sub))
    return w, paths


def test_identity_resample_keeps_every_figure(world):
    w, paths = world
    prep = prepare(w.dataroot, w.version, w.split, paths["harsh"])
    same = resample_scenes(prep, np.arange(4))
    assert metrics_from_prepared(same)[0] == metrics_from_prepared(prep)[0]


def test_a_resampled_scene_scores_as_a_split_of_that_scene(world):
    """Drawing scene 2 alone gives the figures of a split holding only scene 2."""
    w, paths = world
    splits_path = Path(w.dataroot) / w.version / "splits.json"
    splits = json.loads(splits_path.read_text())
    splits["only_2"] = [splits[w.split][2]]
    splits_path.write_text(json.dumps(splits))
    prep = prepare(w.dataroot, w.version, w.split, paths["harsh"])
    drawn = metrics_from_prepared(resample_scenes(prep, np.array([2])))[0]
    with pytest.warns(InputWarning, match="30 result samples are not in the evaluated"):
        alone = evaluate_fast(w.dataroot, w.version, "only_2", paths["harsh"])  # as the devkit
    assert drawn["amota"] == pytest.approx(alone["amota"], abs=1e-12)
    for cls, value in alone["label_metrics"]["amota"].items():
        got = drawn["label_metrics"]["amota"][cls]
        assert (np.isnan(got) and np.isnan(value)) or got == pytest.approx(value, abs=1e-12)
    for key in ("mota", "ids", "fp", "fn", "tp"):
        assert drawn[key] == pytest.approx(alone[key])


def test_paired_bootstrap_is_exact_on_equal_inputs_and_antisymmetric(world):
    w, paths = world
    mild = prepare(w.dataroot, w.version, w.split, paths["mild"])
    harsh = prepare(w.dataroot, w.version, w.split, paths["harsh"])
    same = paired_bootstrap(mild, mild, n=10, seed=4)
    assert same.diff == 0.0 and same.diff_low == same.diff_high == 0.0
    ab = paired_bootstrap(mild, harsh, n=20, seed=4)
    ba = paired_bootstrap(harsh, mild, n=20, seed=4)
    np.testing.assert_allclose(ab.draws, -ba.draws, atol=1e-12)
    assert ab.diff < 0 and ab.diff_low <= ab.diff_high < 0  # the harsher result is worse
    assert set(ab.per_class) <= set(metrics_from_prepared(mild)[0]["label_metrics"]["amota"])
