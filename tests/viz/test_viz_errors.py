"""Error views: the boxes drawn as false positives, misses and identity switches are the fast
evaluator's, frame by frame; they add up to its FP / FN / IDS; the summary page ranks the scenes
by them."""

from __future__ import annotations

import numpy as np
import pytest

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.eval.nuscenes.fast import evaluate_fast
from easypoly.viz import layer, plot_error_summary, split_errors
from easypoly.viz.errors import error_figure
from easypoly.viz.outcomes import MISS

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def errors(world):
    w, results = world
    return split_errors(w.dataroot, w.version, w.split, results)


def test_counts_are_the_evaluators(world, errors):
    w, results = world
    summary = evaluate_fast(w.dataroot, w.version, w.split, results)
    counts = errors.frame_counts()
    totals = {key: int(counts[key].sum()) for key in ("fp", "fn", "ids")}
    assert totals == {key: summary[key] for key in ("fp", "fn", "ids")}
    assert min(totals.values()) > 0  # the submission has every kind of error
    for cls, fp in summary["label_metrics"]["fp"].items():
        if np.isnan(fp):
            continue
        assert errors.thresholds[cls] < np.inf
        mine = errors.pred.label == NUSCENES_TRACKING_CLASSES.index(cls)
        assert int((errors.false_positive & mine).sum()) == fp, cls


def test_drawn_boxes_are_the_counted_ones(errors):
    drawn = {"fp": 0, "fn": 0, "ids": 0}
    for s in range(len(errors.scene_names)):
        fig, view = error_figure(errors, s)
        for k in range(len(view.frames)):
            view.draw(k)
            n = {key: len(layer(fig, key).get_paths()) for key in drawn}
            assert n == view.counts(k), (s, k)
            for key in drawn:
                drawn[key] += n[key]
            f = view.frames[k]
            # Every evaluator box of the frame is drawn once, at the evaluator's position.
            gt_xy = errors.gt.xy[errors.gt.frame == f]
            shown = [layer(fig, key).get_paths() for key in ("gt", "fn", "ids")]
            centres = np.array([p.vertices[:4].mean(axis=0) for ps in shown for p in ps])
            assert len(centres) == len(gt_xy)
            if len(gt_xy):
                np.testing.assert_allclose(np.sort(centres, axis=0), np.sort(gt_xy, axis=0))
            active = (errors.pred.frame == f) & errors.pred_active
            assert len(layer(fig, "tp").get_paths()) + n["fp"] == active.sum()
    assert drawn == {key: int(v) for key, v in zip(drawn, (
        errors.false_positive.sum(), (errors.gt_status == MISS).sum(),
        (errors.gt_status == 2).sum()), strict=True)}  # fmt: skip


def test_interpolated_boxes_take_their_tracks_geometry(world, errors):
    from easypoly.viz.scene import load_nuscenes_scene

    w, results = world
    scene = load_nuscenes_scene(w.dataroot, w.version, w.split, results, 0)
    fig, view = error_figure(errors, 0, scene_frames=scene)
    geo, rows = view.pred_geo, view.pred_rows
    assert "?" not in set(geo.ids)  # every evaluator box found its file box or its track's
    read = {(x, y) for b in scene.tracks for x, y in b.xy.tolist()}
    interpolated = [j for j, r in enumerate(rows) if tuple(errors.pred.xy[r]) not in read]
    assert interpolated  # the dropped boxes are interpolated by the evaluator
    for j in interpolated:
        same = [b.wl[b.ids == geo.ids[j]] for b in scene.tracks]
        assert any(np.allclose(geo.wl[j], wl) for part in same for wl in part)


def test_summary_page_worst_scenes_first(errors):
    c = errors.scene_counts()
    fig = plot_error_summary(errors)
    bars = fig.axes[0]
    names = [t.get_text() for t in bars.get_yticklabels()]
    order = [errors.scene_names.index(n) for n in names]
    assert sorted(order) == list(range(len(errors.scene_names)))
    assert list(c["mota"][order]) == sorted(c["mota"])
    for container in bars.containers:
        key = {"miss": "fn", "false positive": "fp", "ID switch": "ids"}[container.get_label()]
        widths = [patch.get_width() for patch in container.patches]
        np.testing.assert_array_equal(widths, c[key][order])
    heat = next(im for ax in fig.axes for im in ax.images if im.get_gid() == "summary_heat")
    per_frame = errors.frame_counts()
    row0 = errors.scene_frames(order[0])
    np.testing.assert_array_equal(
        np.asarray(heat.get_array())[0, : len(row0)],
        (per_frame["fp"] + per_frame["fn"] + per_frame["ids"])[row0],
    )
