"""Metric curves: each line is a class's per-threshold metric from the fast evaluator, drawn
from the first recall threshold it reaches, as the devkit draws it; two runs overlay."""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.eval.nuscenes.fast import tracking_config
from easypoly.sim.perturb import Perturbation, write_perturbed_submission
from easypoly.viz import metric_curves, plot_curves

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def runs(world, tmp_path_factory):
    w, results = world
    worse = tmp_path_factory.mktemp("curves") / "worse.json"
    harsh = Perturbation(drop=0.3, new_id=0.1, jitter=1.0, false_positives=4.0)
    write_perturbed_submission(worse, w.dataroot, w.version, w.split, seed=4, perturbation=harsh)
    return {
        "a": metric_curves(w.dataroot, w.version, w.split, results),
        "b": metric_curves(w.dataroot, w.version, w.split, worse),
    }


def _lines(fig) -> dict:
    return {line.get_gid(): line for ax in fig.axes for line in ax.lines if line.get_gid()}


def test_lines_are_the_metric_data(runs):
    metrics = ("mota", "motp", "recall", "fp")
    fig = plot_curves({"a": runs["a"]}, metrics=metrics)
    lines = _lines(fig)
    colors = tracking_config()["tracking_colors"]
    _, per_class = runs["a"]
    drawn = 0
    for cls, data in per_class.items():
        valid = np.flatnonzero(~np.isnan(data["confidence"]))
        for metric in metrics:
            line = lines.get(f"a:{cls}:{metric}")
            if not len(valid):
                assert line is None
                continue
            drawn += 1
            np.testing.assert_array_equal(line.get_xdata(), data["recall_hypo"][valid[0] :])
            np.testing.assert_array_equal(line.get_ydata(), data[metric][valid[0] :])
            assert line.get_color() == colors[cls]
    assert drawn == len(lines) >= 3 * len(metrics)
    assert [ax.get_ylabel() for ax in fig.axes] == [m.upper() for m in metrics]
    assert fig.axes[0].get_ylim() == (0.0, 1.0) and fig.axes[3].get_yscale() == "symlog"


def test_two_runs_overlay_solid_and_dashed(runs):
    fig = plot_curves(runs, metrics=("mota",))
    lines = _lines(fig)
    a = {g.split(":")[1] for g in lines if g.startswith("a:")}
    b = {g.split(":")[1] for g in lines if g.startswith("b:")}
    assert a and b and len(lines) == len(a) + len(b)
    assert {lines[f"a:{c}:mota"].get_linestyle() for c in a} == {"-"}
    assert {lines[f"b:{c}:mota"].get_linestyle() for c in b} == {"--"}
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("a (AMOTA") for t in legend) and any(
        t.startswith("b (") for t in legend
    )
