"""KITTI inputs that used to give silently wrong results (issue 11): sizes that are not
positive, a sequence without detection files, a class without ground truth."""

from __future__ import annotations

import json
import math

import pytest

from easypoly.cli import main
from easypoly.datasets.kitti import read_detections, read_labels, read_results, read_seqmap
from easypoly.datasets.kitti.detection_files import read_detection_split
from easypoly.errors import InputError
from easypoly.eval.kitti.hota import load_pairs
from easypoly.eval.kitti.mot import evaluate_class

DONT_CARE = "0 -1 DontCare -1 -1 -10 356.4 195.8 374.1 216.6 -1 -1 -1 -1000 -1000 -1000 -10\n"


def _car(frame: int, track: int = 0, dims: str = "1.52 1.68 4.45", score: str = "") -> str:
    x = 2.0 + 0.5 * frame
    return (
        f"{frame} {track} Car 0 0 -1.79 700.0 180.0 900.0 300.0 {dims} {x} 1.61 12.0 -1.58{score}\n"
    )


def _pedestrian(frame: int, track: int = 7) -> str:
    return (
        f"{frame} {track} Pedestrian 0 0 0.2 300.0 150.0 340.0 260.0 1.8 0.6 0.8 -3.0 1.6 9.0 "
        "0.1 0.9\n"
    )


@pytest.mark.parametrize("dims", ["-1.52 1.68 4.45", "1.52 0 4.45", "1.52 1.68 -4.45"])
def test_sizes_must_be_positive_except_dont_care(tmp_path, dims):
    labels = tmp_path / "labels.txt"
    labels.write_text(DONT_CARE + _car(0) + _car(1, dims=dims))
    with pytest.raises(InputError, match=r"labels\.txt: data row 3: dimensions \(h w l\)"):
        read_labels(labels)
    results = tmp_path / "results.txt"
    results.write_text(_car(0, score=" 0.9") + _car(1, dims=dims, score=" 0.9"))
    with pytest.raises(InputError, match=r"results\.txt: data row 2: dimensions"):
        read_results(results)
    h, w, l = dims.split()
    det = tmp_path / "det.txt"
    det.write_text(
        "0,2,786.7,180.1,1241.0,374.0,12.2,1.52,1.68,4.45,2.9,1.6,6.4,-1.58,-2.0\n"
        f"1,2,786.7,180.1,1241.0,374.0,12.2,{h},{w},{l},2.9,1.6,6.4,-1.58,-2.0\n"
    )
    with pytest.raises(InputError, match=r"det\.txt: data row 2: dimensions \(h w l\) must be"):
        read_detections(det)
    # KITTI's DontCare rows (dimensions -1) stay readable
    labels.write_text(DONT_CARE + _car(0))
    assert len(read_labels(labels)) == 2


def test_sequence_without_any_detection_file_is_an_error(tmp_path):
    for kitti_type in ("Car", "Pedestrian", "Cyclist"):
        (tmp_path / kitti_type).mkdir()
        (tmp_path / kitti_type / "0000.txt").write_text("")
    (tmp_path / "Car" / "0001.txt").write_text("")  # Car only: fine
    out, _ = read_detection_split(tmp_path, ["0000", "0001"])
    assert len(out["0000"]) == len(out["0001"]) == 0
    with pytest.raises(InputError, match=r"no detection file for sequence 0002, 0003 in Car"):
        read_detection_split(tmp_path, ["0000", "0002", "0003"])


def _eval_world(tmp_path):
    labels, results = tmp_path / "labels", tmp_path / "results"
    labels.mkdir()
    results.mkdir()
    (labels / "0000.txt").write_text("".join(_car(f) for f in range(4)))
    (results / "0000.txt").write_text(
        "".join(_car(f, score=" 0.9") for f in range(4)) + "".join(_pedestrian(f) for f in range(3))
    )
    seqmap = tmp_path / "one.seqmap"
    seqmap.write_text("0000 empty 000000 000004\n")
    return labels, results, seqmap


def test_class_without_ground_truth_has_undefined_rates(tmp_path, capsys):
    labels_dir, results_dir, seqmap_path = _eval_world(tmp_path)
    seqmap = read_seqmap(seqmap_path)
    labels, results = load_pairs(labels_dir, results_dir, seqmap)
    car = evaluate_class(labels, results, seqmap, "car")
    assert car["n_gt"] == 4 and car["MOTA"] == 1.0
    for cls, fp in (("pedestrian", 3), ("cyclist", 0)):
        res = evaluate_class(labels, results, seqmap, cls)
        assert res["n_gt"] == 0 and res["FP"] == fp
        for key in ("sAMOTA", "AMOTA", "AMOTP", "MOTA", "MOTP"):
            assert math.isnan(res[key]), (cls, key)
    metrics = tmp_path / "m.json"
    argv = [
        "kitti",
        "eval",
        "--labels",
        str(labels_dir),
        "--results",
        str(results_dir),
        "--seqmap",
        str(seqmap_path),
        "--out-metrics",
        str(metrics),
    ]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "inf" not in out
    ped = next(line for line in out.splitlines() if line.startswith("pedestrian"))
    assert ped.split()[1:6] == ["n/a"] * 5
    assert "warning: no pedestrian ground truth" in err and "no cyclist ground truth" in err
    written = json.loads(metrics.read_text())
    assert written["kitti_3d_mot"]["pedestrian"]["MOTA"] is None
    assert written["kitti_3d_mot"]["pedestrian"]["FP"] == 3
    assert written["hota"]["pedestrian"]["HOTA"] is None
    assert written["kitti_3d_mot"]["car"]["MOTA"] == 1.0
