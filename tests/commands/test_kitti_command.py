"""`easypoly kitti track` / `easypoly kitti eval` end to end on small synthetic sequences."""

import json
import re

import numpy as np
import pytest
from shared_data import KITTI, needs_kitti

from easypoly.cli import main
from easypoly.datasets.kitti import project_to_image, read_results

P2 = (
    "7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.72854e+02 2.163791e-01 "
    "0 0 1 2.745884e-03"
)
CALIB = f"""\
P2: {P2}
R0_rect: 1 0 0 0 1 0 0 0 1
Tr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0
"""


def _write_world(root, n_frames=30):
    """Two cars driving away and a pedestrian, as labels and PointRCNN-style detections."""
    (root / "det" / "Car").mkdir(parents=True)
    (root / "det" / "Pedestrian").mkdir()
    (root / "calib").mkdir()
    (root / "labels").mkdir()
    (root / "calib" / "0000.txt").write_text(CALIB)
    (root / "seqmap").write_text(f"0000 empty 000000 {n_frames:06d}\n")
    p2 = np.array([float(v) for v in P2.split()]).reshape(3, 4)

    def box2d(x, y, z, h, w, l, ry):
        b, _ = project_to_image(np.array([[x, y, z]]), np.array([[h, w, l]]), [ry], p2)
        return " ".join(f"{v:.2f}" for v in b[0])

    cars, peds, labels = [], [], []
    for f in range(n_frames):
        for tid, (x, z0, v) in enumerate([(-3.0, 8.0, 0.5), (3.0, 15.0, 0.2)]):
            z = z0 + v * f
            b = box2d(x, 1.6, z, 1.5, 1.6, 4.0, -1.5708)
            cars.append(f"{f},2,{b.replace(' ', ',')},{8 - tid},1.5,1.6,4.0,{x},1.6,{z},-1.5708,0")
            labels.append(f"{f} {tid} Car 0 0 0 {b} 1.5 1.6 4.0 {x} 1.6 {z} -1.5708")
        z = 10.0 + 0.1 * f
        b = box2d(1.0, 1.7, z, 1.75, 0.6, 0.8, 0.0)
        peds.append(f"{f},1,{b.replace(' ', ',')},5,1.75,0.6,0.8,1.0,1.7,{z},0,0")
        labels.append(f"{f} 5 Pedestrian 0 0 0 {b} 1.75 0.6 0.8 1.0 1.7 {z} 0")
    (root / "det" / "Car" / "0000.txt").write_text("\n".join(cars) + "\n")
    (root / "det" / "Pedestrian" / "0000.txt").write_text("\n".join(peds) + "\n")
    (root / "labels" / "0000.txt").write_text("\n".join(labels) + "\n")


def test_track_then_eval(tmp_path, capsys):
    _write_world(tmp_path)
    out = tmp_path / "out"
    rc = main(
        [
            "kitti", "track", "--detections", str(tmp_path / "det"), "--seqmap",
            str(tmp_path / "seqmap"), "--calib", str(tmp_path / "calib"), "--out", str(out),
            "--set", "lifecycle.hits_tau=0",  # rows carry their detections' scores as they are
        ]
    )  # fmt: skip
    assert rc == 0
    assert (out / "config.yaml").is_file()
    res = read_results(out / "0000.txt")
    assert set(res.obj_type) == {"Car", "Pedestrian"}
    assert len(np.unique(res.track_id)) == 3  # one id per object
    cars = res.take(res.obj_type == "Car")
    assert np.all(cars.bbox[:, 3] - cars.bbox[:, 1] > 25)  # the detections' 2D boxes
    # default --score-out detector: the detections' logits, bit for bit (matched every frame)
    assert set(np.unique(res.score).tolist()) == {5.0, 7.0, 8.0}
    metrics = tmp_path / "metrics.json"
    capsys.readouterr()
    rc = main(
        [
            "kitti", "eval", "--labels", str(tmp_path / "labels"), "--results", str(out),
            "--seqmap", str(tmp_path / "seqmap"), "--classes", "car,pedestrian",
            "--out-metrics", str(metrics),
        ]
    )  # fmt: skip
    assert rc == 0
    printed = capsys.readouterr().out
    assert "sAMOTA" in printed and "HOTA" in printed
    data = json.loads(metrics.read_text())
    car = data["kitti_3d_mot"]["car"]
    # (with so few boxes the sampled score thresholds are coarse: check counts, not MOTA)
    assert (car["IDS"], car["FP"], car["FRAG"]) == (0, 0, 0)
    assert car["sAMOTA"] > 0.3
    hota = data["hota"]["car"]
    assert hota["HOTA"] > 0.8 and hota["MOTA"] == pytest.approx(1.0) and hota["IDSW"] == 0


def test_eval_missing_result_file_is_a_user_error(tmp_path, capsys):
    _write_world(tmp_path)
    (tmp_path / "empty").mkdir()
    rc = main(
        [
            "kitti", "eval", "--labels", str(tmp_path / "labels"), "--results",
            str(tmp_path / "empty"), "--seqmap", str(tmp_path / "seqmap"),
        ]
    )  # fmt: skip
    assert rc == 2
    assert "0000.txt" in capsys.readouterr().err


def test_track_bad_detection_folder(tmp_path, capsys):
    _write_world(tmp_path)
    rc = main(
        [
            "kitti", "track", "--detections", str(tmp_path / "calib"), "--seqmap",
            str(tmp_path / "seqmap"), "--calib", str(tmp_path / "calib"), "--out",
            str(tmp_path / "out"),
        ]
    )  # fmt: skip
    assert rc == 2
    assert "sub-folders" in capsys.readouterr().err


def test_eval_rejects_unknown_class(tmp_path):
    _write_world(tmp_path)
    with pytest.raises(SystemExit):
        main(["kitti", "eval"])  # required options missing: argparse exits
    rc = main(
        [
            "kitti", "eval", "--labels", str(tmp_path / "labels"), "--results",
            str(tmp_path / "labels"), "--seqmap", str(tmp_path / "seqmap"), "--classes", "truck",
        ]
    )  # fmt: skip
    assert rc == 2


def test_track_scores_and_exact_means(tmp_path):
    _write_world(tmp_path)
    runs = {}
    for mode in ("frame", "track"):
        out = tmp_path / mode
        rc = main(
            [
                "kitti", "track", "--detections", str(tmp_path / "det"), "--seqmap",
                str(tmp_path / "seqmap"), "--calib", str(tmp_path / "calib"), "--out", str(out),
                "--scores", mode, "--quiet",
            ]
        )  # fmt: skip
        assert rc == 0
        runs[mode] = read_results(out / "0000.txt")
    frame, track = runs["frame"], runs["track"]
    np.testing.assert_array_equal(frame.track_id, track.track_id)
    for tid in np.unique(track.track_id):
        sel = track.track_id == tid
        assert np.all(track.score[sel] == track.score[sel][0])
        assert track.score[sel][0] == pytest.approx(frame.score[sel].mean(), abs=1e-9)
    metrics = tmp_path / "metrics.json"
    rc = main(
        [
            "kitti", "eval", "--labels", str(tmp_path / "labels"), "--results",
            str(tmp_path / "track"), "--seqmap", str(tmp_path / "seqmap"),
            "--exact-means", "--hota-min-score", "car=9.0", "--out-metrics", str(metrics),
        ]
    )  # fmt: skip
    assert rc == 0
    data = json.loads(metrics.read_text())
    assert data["exact_means"] is True
    assert data["kitti_3d_mot"]["car"]["TP"] > 0
    assert data["hota"]["car"]["HOTA"] == 0.0  # no car track has a mean score (logit) of 9
    assert data["hota"]["pedestrian"]["HOTA"] > 0.5  # no threshold for pedestrians


@pytest.mark.parametrize("item", ["car", "car=high", "truck=0.5"])
def test_eval_rejects_bad_hota_min_score(tmp_path, capsys, item):
    _write_world(tmp_path)
    rc = main(
        [
            "kitti", "eval", "--labels", str(tmp_path / "labels"), "--results",
            str(tmp_path / "labels"), "--seqmap", str(tmp_path / "seqmap"),
            "--hota-min-score", item,
        ]
    )  # fmt: skip
    assert rc == 2
    assert "--hota-min-score" in capsys.readouterr().err


def _rewrite_scores(src, dst, transform, sequences=None) -> None:
    """Copy a detection folder (``Type/<seq>.txt`` CSVs; all or the given sequences), the
    score column mapped through ``transform(scores)`` and written exactly (17 digits)."""
    for file in sorted(src.glob("*/*.txt")):
        if sequences is not None and file.stem not in sequences:
            continue
        rows = [line.split(",") for line in file.read_text().splitlines() if line.strip()]
        scores = transform(np.array([float(r[6]) for r in rows])) if rows else []
        for r, s in zip(rows, scores, strict=True):
            r[6] = f"{s:.17g}"
        (dst / file.parent.name).mkdir(parents=True, exist_ok=True)
        (dst / file.parent.name / file.name).write_text("".join(",".join(r) + "\n" for r in rows))


def _track(detections, out, seqmap, calib, *extra) -> int:
    return main(
        [
            "kitti", "track", "--detections", str(detections), "--seqmap", str(seqmap),
            "--calib", str(calib), "--out", str(out), *extra,
        ]
    )  # fmt: skip


def test_probability_detector_tracks_like_its_logits(tmp_path, capsys):
    """The same boxes with probability scores (a PV-RCNN-like export) and with logits
    (PointRCNN-like, -0.9 to 15.7) give the same result files under ``auto``."""
    from easypoly.datasets.kitti import sigmoid

    _write_world(tmp_path)
    rng = np.random.default_rng(3)
    logits, probs = tmp_path / "logits", tmp_path / "probs"
    _rewrite_scores(tmp_path / "det", logits, lambda s: rng.uniform(-0.9, 15.7, len(s)))
    _rewrite_scores(logits, probs, sigmoid)
    seqmap, calib = tmp_path / "seqmap", tmp_path / "calib"
    capsys.readouterr()
    same = ("--score-out", "tracker")  # both written as probabilities
    assert _track(logits, tmp_path / "a", seqmap, calib, *same) == 0
    assert "scores: logits (sigmoid applied; detected), range -0." in capsys.readouterr().out
    assert _track(probs, tmp_path / "b", seqmap, calib, *same) == 0
    assert "scores: probabilities (kept; detected), range 0.2942..1;" in capsys.readouterr().out
    a, b = (tmp_path / "a" / "0000.txt").read_text(), (tmp_path / "b" / "0000.txt").read_text()
    assert a == b and len(a.splitlines()) > 30
    # by default each in its detector's scale: the same rows, logits beside probabilities
    assert _track(logits, tmp_path / "g", seqmap, calib) == 0
    assert _track(probs, tmp_path / "h", seqmap, calib) == 0
    g, h = (read_results(tmp_path / x / "0000.txt") for x in "gh")
    np.testing.assert_array_equal(g.location, h.location)
    np.testing.assert_allclose(sigmoid(g.score), h.score, rtol=1e-12)
    assert g.score.max() > 1.0 >= h.score.max()
    # forcing the wrong scale: a warning (logit on probabilities), an error (the reverse)
    assert _track(probs, tmp_path / "c", seqmap, calib, "--score-scale", "logit", *same) == 0
    err = capsys.readouterr().err
    assert f"warning: {probs}: score='sigmoid' on scores that all lie in [0, 1]" in err
    assert (tmp_path / "c" / "0000.txt").read_text() != a  # squeezed into [0.5, 0.73]
    rc = _track(logits, tmp_path / "d", seqmap, calib, "--score-scale", "probability")
    assert rc == 2
    assert re.search(r"Car/0000.txt: data row 2: score \S+ is outside", capsys.readouterr().err)
    rc = _track(probs, tmp_path / "e", seqmap, calib, "--score-scale", "probability", *same)
    assert rc == 0 and (tmp_path / "e" / "0000.txt").read_text() == a
    assert _track(probs, tmp_path / "f", seqmap, calib, "--score-scale", "raw") == 0
    assert "scores: raw values (no transform; forced)" in capsys.readouterr().out


@pytest.mark.kitti
@needs_kitti
def test_pointrcnn_as_probabilities_tracks_identically(tmp_path, capsys):
    """Real data: PointRCNN's logits converted to probabilities give identical result files."""
    from easypoly.datasets.kitti import sigmoid

    (tmp_path / "seqmap").write_text("0006 empty 000000 000270\n0012 empty 000000 000078\n")
    logits, probs = KITTI / "detections" / "pointrcnn", tmp_path / "probs"
    _rewrite_scores(logits, probs, sigmoid, sequences=("0006", "0012"))
    calib = KITTI / "calib"
    capsys.readouterr()
    same = ("--score-out", "tracker")  # both written as probabilities
    assert _track(logits, tmp_path / "a", tmp_path / "seqmap", calib, *same) == 0
    assert "scores: logits (sigmoid applied; detected)" in capsys.readouterr().out
    assert _track(probs, tmp_path / "b", tmp_path / "seqmap", calib, *same) == 0
    assert "scores: probabilities (kept; detected)" in capsys.readouterr().out
    for seq in ("0006", "0012"):
        a = (tmp_path / "a" / f"{seq}.txt").read_text()
        assert a == (tmp_path / "b" / f"{seq}.txt").read_text() and a
