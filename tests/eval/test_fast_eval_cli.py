"""``easypoly eval`` uses the fast evaluator unless ``--official`` is given."""

from __future__ import annotations

import json

from easypoly.cli import main
from easypoly.eval.nuscenes.fast import evaluate_fast
from easypoly.sim import simulate_world
from easypoly.sim.perturb import write_perturbed_submission


def test_eval_command_defaults_to_fast(tmp_path, capsys):
    world = simulate_world(tmp_path / "world", scenes=1, samples=6, seed=4)
    results = tmp_path / "tracks.json"
    write_perturbed_submission(results, world.dataroot, world.version, world.split, seed=1)
    out = tmp_path / "summary.json"
    argv = [
        "eval",
        "--dataroot",
        str(world.dataroot),
        "--version",
        world.version,
        "--split",
        world.split,
        "--results",
        str(results),
        "--out-metrics",
        str(out),
    ]
    assert main(argv) == 0
    assert "fast" in capsys.readouterr().out
    written = json.loads(out.read_text())
    direct = evaluate_fast(world.dataroot, world.version, world.split, results)
    assert written["amota"] == direct["amota"] and written["ids"] == direct["ids"]
