"""Bird's-eye views: what the figure's collections hold is what the scene's frame holds (one box
and one colour per track, headings, trails, ground truth, ego), colours are stable, and a crowded
frame is drawn with the same few artists, quickly."""

from __future__ import annotations

import time

import numpy as np
import pytest

from easypoly.viz import (
    layer,
    load_kitti_sequence,
    load_nuscenes_scene,
    plot_frame,
    track_colors,
)
from easypoly.viz.bev import box_corners
from easypoly.viz.scene import FrameBoxes, SceneFrames

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def scene(world):
    w, results = world
    return load_nuscenes_scene(w.dataroot, w.version, w.split, results, 1)


def _unique_rows(colors: np.ndarray) -> int:
    return len(np.unique(np.round(np.asarray(colors)[:, :3], 9), axis=0))


def test_one_box_heading_and_colour_per_track(scene):
    for k in (0, 5, len(scene) - 1):
        boxes = scene.tracks[k]
        fig = plot_frame(scene, k)
        tracks = layer(fig, "tracks")
        verts = np.array([p.vertices[:4] for p in tracks.get_paths()])
        assert len(verts) == len(boxes) > 0
        np.testing.assert_allclose(verts.mean(axis=1), boxes.xy, atol=1e-9)
        np.testing.assert_allclose(verts, box_corners(boxes.xy, boxes.wl, boxes.yaw), atol=1e-9)
        assert _unique_rows(tracks.get_edgecolor()) == len(set(boxes.ids)) == len(boxes)
        np.testing.assert_allclose(tracks.get_edgecolor()[:, :3], track_colors(boxes.ids))
        assert len(layer(fig, "tracks_heading").get_segments()) == len(boxes)
        assert len(layer(fig, "gt").get_paths()) == len(scene.gt[k])
        ego = layer(fig, "ego").get_paths()[0].vertices[:4]
        np.testing.assert_allclose(ego.mean(axis=0), scene.ego_xy[k], atol=1e-9)


def test_colours_are_stable_and_distinct():
    ids = ["0", "1", "2", "17", "3", "abc", "cda8ea406dbacce96bf17723a186c1be"]
    colors = track_colors(ids)
    assert _unique_rows(colors) == len(ids)
    np.testing.assert_array_equal(track_colors(["17", "abc"]), colors[[3, 5]])
    np.testing.assert_array_equal(track_colors([17]), track_colors(["17"]))
    assert ((colors >= 0) & (colors <= 1)).all()


def test_trails_are_past_positions_of_the_same_track(scene):
    k, trail = 8, 3
    fig = plot_frame(scene, k, trail=trail)
    segments = layer(fig, "trails").get_segments()
    now = {i: xy for i, xy in zip(scene.tracks[k].ids, scene.tracks[k].xy, strict=True)}
    expected = 0
    for tid in now:
        past = [scene.tracks[j].xy[scene.tracks[j].ids == tid] for j in range(k - trail, k + 1)]
        points = np.concatenate(past)
        if len(points) > 1:
            expected += 1
            assert any(s.shape == points.shape and np.allclose(s, points) for s in segments), tid
    assert len(segments) == expected > 0


def test_ground_truth_beside_and_none(scene):
    k = 4
    fig = plot_frame(scene, k, gt="beside")
    gt_ax, track_ax = fig.axes[:2]
    gt = layer(gt_ax, "gt")
    assert len(gt.get_paths()) == len(scene.gt[k]) and layer(gt_ax, "tracks") is None
    assert _unique_rows(gt.get_edgecolor()) == len(scene.gt[k])
    assert len(layer(track_ax, "tracks").get_paths()) == len(scene.tracks[k])
    assert layer(plot_frame(scene, k, gt="none"), "gt") is None


def test_filters_and_notebook_axes(scene):
    from easypoly.viz._mpl import new_figure

    k = 3
    kept = scene.select(classes=["car"], min_score=0.5).tracks[k]
    assert set(kept.label) <= {"car"} and (kept.score >= 0.5).all()
    fig = new_figure(4, 4)
    ax = fig.add_subplot(1, 2, 2)
    assert plot_frame(scene.select(["car"], 0.5), k, ax=ax) is fig
    assert len(layer(ax, "tracks").get_paths()) == len(kept)


def test_crowded_frame_is_fast_and_uses_collections():
    rng = np.random.default_rng(0)
    n, frames = 3000, 3
    boxes = [
        FrameBoxes(
            xy=rng.uniform(-50, 50, (n, 2)),
            wl=np.tile([1.9, 4.5], (n, 1)),
            yaw=rng.uniform(-np.pi, np.pi, n),
            ids=np.array([str(i) for i in range(n)], object),
            label=np.full(n, "car", dtype=object),
            score=np.ones(n),
        )  # fmt: skip
        for _ in range(frames)
    ]
    scene = SceneFrames(
        "crowd", np.arange(frames) * 0.5, np.zeros((frames, 2)), np.zeros(frames), boxes,
        boxes, [str(i) for i in range(frames)],
    )  # fmt: skip
    start = time.perf_counter()
    fig = plot_frame(scene, 2)
    fig.canvas.draw()
    seconds = time.perf_counter() - start
    assert len(layer(fig, "tracks").get_paths()) == n
    assert len(layer(fig, "trails").get_segments()) == n
    ax = fig.axes[0]
    assert len(ax.collections) <= 8 and not ax.patches and len(ax.texts) == 0
    assert seconds < 5.0, seconds


def test_kitti_sequence_in_the_ground_plane(tmp_path):
    from easypoly.datasets.kitti.files import KittiObjects, write_results
    from easypoly.datasets.kitti.frames import camera_to_ground

    n = 4
    objects = KittiObjects(
        frame=np.array([0, 0, 1, 2]), track_id=np.array([3, 5, 3, 3]),
        obj_type=np.array(["Car", "Pedestrian", "Car", "Van"]), truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64), alpha=np.zeros(n), bbox=np.zeros((n, 4)),
        dimensions=np.tile([1.5, 1.6, 3.9], (n, 1)),
        location=np.array([[1.0, 1.6, 10.0], [-2.0, 1.7, 8.0], [1.0, 1.6, 11.0], [0, 1, 5.0]]),
        rotation_y=np.array([0.1, -1.2, 0.1, 0.0]), score=np.array([0.9, 0.8, 0.85, 0.5]),
    )  # fmt: skip
    write_results(tmp_path / "res" / "0007.txt", objects)
    (tmp_path / "lab").mkdir()
    rows = (tmp_path / "res" / "0007.txt").read_text().splitlines()
    labels = "".join(" ".join(r.split()[:17]) + "\n" for r in rows)  # labels have no score
    (tmp_path / "lab" / "0007.txt").write_text(labels)
    scene = load_kitti_sequence(tmp_path / "res", "0007", tmp_path / "lab")
    assert len(scene) == 3 and len(scene.tracks[2]) == 0  # Van is not tracked
    center, size, yaw = camera_to_ground(objects.location, objects.dimensions, objects.rotation_y)
    first = scene.tracks[0]
    np.testing.assert_allclose(first.xy, center[:2, :2])
    np.testing.assert_allclose(first.yaw, yaw[:2])
    assert list(first.ids) == ["3", "5"] and list(scene.gt[1].ids) == ["3"]
    fig = plot_frame(scene, 1, radius=None)
    assert len(layer(fig, "tracks").get_paths()) == 1
    assert len(layer(fig, "trails").get_segments()) == 1  # track 3 over frames 0 and 1
