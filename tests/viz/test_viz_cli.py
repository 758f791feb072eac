"""``easypoly viz``: each sub-command writes the picture it names, a PNG of the drawn size or a
GIF with one frame per scene frame; bad requests are errors that say what to do."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from easypoly.cli import main
from easypoly.viz import animate

pytest.importorskip("matplotlib")


def _args(world, *extra):
    w, results = world
    return [
        "--dataroot", str(w.dataroot), "--version", w.version, "--split", w.split,
        "--results", str(results), *extra,
    ]  # fmt: skip


def _png(path):
    from PIL import Image

    with Image.open(path) as image:
        assert image.format == "PNG"
        pixels = np.asarray(image.convert("RGB"))
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 10  # a picture, not a blank page
    return pixels.shape


def test_bev_png_and_gif(world, tmp_path, capsys):
    png, gif = tmp_path / "bev.png", tmp_path / "bev.gif"
    assert (
        main(
            [
                "viz",
                "bev",
                *_args(world, "--scene", "1", "--frame", "3", "--dpi", "50", "--out", str(png)),
            ]
        )
        == 0
    )
    assert _png(png) == (350, 320, 3)  # 6.4 x 7.0 in at 50 dpi
    assert "frame 3" in capsys.readouterr().out
    argv = [
        "viz",
        "bev",
        *_args(world, "--frames", "2:5", "--gt", "beside", "--no-progress", "--dpi", "40"),
    ]
    assert main([*argv, "--out", str(gif)]) == 0
    from PIL import Image

    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames == 3


def test_mp4_without_ffmpeg_falls_back_to_gif(world, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(animate, "ffmpeg_available", lambda: False)
    out = tmp_path / "scene.mp4"
    argv = [
        "viz",
        "errors",
        *_args(world, "--frames", "0:2", "--no-progress", "--dpi", "40", "--out", str(out)),
    ]
    assert main(argv) == 0
    assert not out.exists() and (tmp_path / "scene.gif").is_file()
    assert "ffmpeg not found" in capsys.readouterr().err


def test_errors_summary_and_curves_pngs(world, tmp_path, capsys):
    w, results = world
    for command, extra in (
        ("errors", ["--scene", "0", "--frame", "5", "--dpi", "50"]),
        ("summary", ["--top", "5", "--dpi", "50"]),
    ):
        out = tmp_path / f"{command}.png"
        assert main(["viz", command, *_args(world, *extra, "--out", str(out))]) == 0, command
        _png(out)
    out = capsys.readouterr().out
    assert "FP " in out and "worst scene-" in out
    compare = tmp_path / "compare.png"
    argv = ["viz", "curves", "--dataroot", str(w.dataroot), "--version", w.version, "--split",
            w.split, "--compare", str(results), str(results), "--names", "x", "y",
            "--metrics", "mota", "recall", "--dpi", "50", "--out", str(compare)]  # fmt: skip
    assert main(argv) == 0 and _png(compare)
    assert "x AMOTA" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bev", "--out", "x.jpg"], "write a .png, .gif or .mp4"),
        (["bev", "--frames", "0:3", "--out", "x.png"], "animation"),
        (["bev", "--scene", "nope", "--out", "x.png"], "no scene 'nope'"),
        (["summary", "--out", "x.gif"], "write a .png"),
        (["curves", "--metrics", "amota", "--out", "x.png"], "--metrics 'amota'"),
        (["summary", "--classes", "tram", "--out", "x.png"], "--classes 'tram'"),
    ],
)
def test_bad_requests_are_errors(world, tmp_path, capsys, argv, message):
    command, *rest = argv
    rest = [str(tmp_path / r) if r.startswith("x.") else r for r in rest]
    assert main(["viz", command, *_args(world, *rest)]) == 2
    assert message in capsys.readouterr().err


def test_kitti_bev(tmp_path, capsys):
    from easypoly.datasets.kitti.files import KittiObjects, write_results

    n = 3
    objects = KittiObjects(
        frame=np.array([0, 1, 1]), track_id=np.array([2, 2, 4]),
        obj_type=np.array(["Car", "Car", "Cyclist"]), truncated=np.zeros(n),
        occluded=np.zeros(n, dtype=np.int64), alpha=np.zeros(n), bbox=np.zeros((n, 4)),
        dimensions=np.tile([1.5, 1.6, 3.9], (n, 1)),
        location=np.array([[1.0, 1.6, 10.0], [1.0, 1.6, 11.0], [-3.0, 1.6, 7.0]]),
        rotation_y=np.zeros(n), score=np.array([0.9, 0.8, 0.7]),
    )  # fmt: skip
    write_results(tmp_path / "res" / "0003.txt", objects)
    out = tmp_path / "k.png"
    argv = ["viz", "bev", "--kitti", "--results", str(tmp_path / "res"), "--scene", "0003",
            "--frame", "1", "--radius", "0", "--dpi", "50", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0 and _png(out)
    assert "KITTI 0003, frame 1: 2 tracks" in capsys.readouterr().out


def test_without_matplotlib_the_error_names_the_extra(world, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["viz", "summary", *_args(world, "--out", str(tmp_path / "s.png"))]) == 2
    assert "pip install 'easypoly[viz]'" in capsys.readouterr().err
    assert not (tmp_path / "s.png").exists()
