"""KITTI HOTA / CLEAR / IDF1 (Kitti2DBox protocol): published figures and TrackEval parity."""

from pathlib import Path

import numpy as np
import pytest
from shared_data import KITTI, needs_kitti

from easypoly.datasets.kitti import (
    KittiObjects,
    read_labels,
    read_results,
    read_seqmap,
    write_results,
)
from easypoly.errors import InputError
from easypoly.eval.kitti.hota import (
    box_ioa,
    box_iou,
    evaluate_hota,
    evaluate_sequences,
    load_pairs,
)

REFERENCE = KITTI / "reference" / "third_party_sha_key"

# TrackEval 1.3.0, Kitti2DBox, val, car, on the reference tracker output (data README).
PUBLISHED = {
    "HOTA": 78.913, "DetA": 75.815, "AssA": 82.412, "LocA": 87.306, "MOTA": 88.400,
    "MOTP": 85.788, "IDF1": 94.031,
}  # fmt: skip
PUBLISHED_COUNTS = {"IDSW": 10, "CLR_FP": 545, "CLR_FN": 417, "Frag": 21}


def test_box_iou_and_ioa():
    a = np.array([[0.0, 0.0, 10.0, 10.0], [5.0, 5.0, 5.0, 9.0]])
    b = np.array([[5.0, 0.0, 15.0, 10.0]])
    np.testing.assert_allclose(box_iou(a, b), [[50 / 150], [0.0]])
    np.testing.assert_allclose(box_ioa(a, b), [[0.5], [0.0]])


def _rows(frame, tid, typ, box, trunc=0, occ=0):
    n = len(frame)
    return KittiObjects(
        frame=np.asarray(frame),
        track_id=np.asarray(tid),
        obj_type=np.asarray(typ),
        truncated=np.full(n, float(trunc)),
        occluded=np.full(n, occ, dtype=np.int64),
        alpha=np.zeros(n),
        bbox=np.asarray(box, dtype=float),
        dimensions=np.ones((n, 3)),
        location=np.ones((n, 3)),
        rotation_y=np.zeros(n),
        score=np.ones(n),
    )


def test_perfect_tracks_and_ignore_rules():
    box = [0.0, 0.0, 50.0, 100.0]
    gt = KittiObjects.concat(
        [
            _rows([0, 1, 2], [7, 7, 7], ["Car"] * 3, [box] * 3),
            _rows([0], [-1], ["DontCare"], [[400.0, 0.0, 600.0, 200.0]]),
            _rows([1], [8], ["Van"], [[200.0, 0.0, 300.0, 100.0]]),
        ]
    )
    tr = KittiObjects.concat(
        [
            _rows([0, 1, 2], [3, 3, 3], ["Car"] * 3, [box] * 3),
            _rows([0], [4], ["Car"], [[450.0, 0.0, 550.0, 100.0]]),  # inside DontCare
            _rows([1], [5], ["Car"], [[200.0, 0.0, 300.0, 100.0]]),  # on the Van
            _rows([2], [6], ["Car"], [[700.0, 0.0, 800.0, 20.0]]),  # 20 px tall
        ]
    )
    res = evaluate_sequences({"s": gt}, {"s": tr}, [("s", 3)], "car")
    assert res["HOTA"] == pytest.approx(1.0)
    assert res["MOTA"] == pytest.approx(1.0)
    assert res["IDF1"] == pytest.approx(1.0)
    assert (res["CLR_FP"], res["CLR_FN"], res["IDSW"]) == (0, 0, 0)


def test_frame_beyond_seqmap_is_an_error():
    gt = _rows([0], [1], ["Car"], [[0.0, 0.0, 50.0, 100.0]])
    tr = _rows([5], [1], ["Car"], [[0.0, 0.0, 50.0, 100.0]])
    with pytest.raises(InputError, match="frame 5"):
        evaluate_sequences({"s": gt}, {"s": tr}, [("s", 3)], "car")


@needs_kitti
def test_reference_tracker_reproduces_published_trackeval_figures():
    res = evaluate_hota(KITTI / "label_02", REFERENCE, KITTI / "splits" / "val.seqmap", ("car",))
    car = res["car"]
    for key, value in PUBLISHED.items():
        assert round(100 * car[key], 3) == pytest.approx(value, abs=1e-9), key
    for key, value in PUBLISHED_COUNTS.items():
        assert car[key] == value, key


def _trackeval(gt_dir: Path, results: dict[str, KittiObjects], seqmap, classes, tmp: Path):
    trackeval = pytest.importorskip("trackeval")
    gt_fol = tmp / "gt"
    (gt_fol / "label_02").mkdir(parents=True)
    for seq, _ in seqmap:
        (gt_fol / "label_02" / f"{seq}.txt").symlink_to((gt_dir / f"{seq}.txt").resolve())
    (gt_fol / "evaluate_tracking.seqmap.val").write_text(
        "".join(f"{seq} empty 000000 {n:06d}\n" for seq, n in seqmap)
    )
    for seq, _ in seqmap:
        write_results(tmp / "trackers" / "ours" / "data" / f"{seq}.txt", results[seq])
    quiet = {"PRINT_CONFIG": False}
    eval_config = trackeval.Evaluator.get_default_eval_config()
    eval_config.update(
        USE_PARALLEL=False, PRINT_RESULTS=False, PRINT_CONFIG=False, TIME_PROGRESS=False,
        OUTPUT_SUMMARY=False, OUTPUT_DETAILED=False, PLOT_CURVES=False, DISPLAY_LESS_PROGRESS=True,
    )  # fmt: skip
    dataset = trackeval.datasets.Kitti2DBox(
        {
            "GT_FOLDER": str(gt_fol),
            "TRACKERS_FOLDER": str(tmp / "trackers"),
            "OUTPUT_FOLDER": str(tmp / "out"),
            "SPLIT_TO_EVAL": "val",
            "CLASSES_TO_EVAL": list(classes),
            "PRINT_CONFIG": False,
        }
    )
    metrics = [
        trackeval.metrics.HOTA(quiet),
        trackeval.metrics.CLEAR(quiet),
        trackeval.metrics.Identity(quiet),
    ]
    out, _ = trackeval.Evaluator(eval_config).evaluate([dataset], metrics)
    return out["Kitti2DBox"]["ours"]["COMBINED_SEQ"]


def _perturbed_tracks(labels: KittiObjects, rng: np.random.Generator) -> KittiObjects:
    """A plausible tracker output built from ground truth: jitter, drops, id swaps, clutter."""
    keep = np.isin(labels.obj_type, ["Car", "Van", "Pedestrian", "Person"])
    keep &= rng.random(len(labels)) > 0.15
    t = labels.take(keep)
    n = len(t)
    typ = np.where(np.isin(t.obj_type, ["Car", "Van"]), "Car", "Pedestrian")
    ids = (
        t.track_id + 1000 * (rng.random(n) < 0.05) + 1000 * (t.frame > 100) * (t.track_id % 3 == 0)
    )
    box = t.bbox + rng.normal(0, 6, (n, 4))
    box[:, 2:] = np.maximum(box[:, 2:], box[:, :2] + 1)
    m = 300
    clutter_xy = rng.uniform(0, 1100, (m, 2)) * [1, 0.3]
    clutter = np.concatenate([clutter_xy, clutter_xy + rng.uniform(10, 120, (m, 2))], 1)
    frames = rng.integers(0, labels.frame.max() + 1, m)
    out = KittiObjects.concat(
        [
            KittiObjects(
                frame=t.frame, track_id=ids, obj_type=typ, truncated=np.zeros(n),
                occluded=np.zeros(n, dtype=np.int64), alpha=t.alpha, bbox=box,
                dimensions=t.dimensions, location=t.location, rotation_y=t.rotation_y,
                score=rng.random(n),
            ),
            KittiObjects(
                frame=frames, track_id=50000 + np.arange(m), obj_type=np.where(
                    rng.random(m) < 0.5, "Car", "Pedestrian"), truncated=np.zeros(m),
                occluded=np.zeros(m, dtype=np.int64), alpha=np.zeros(m), bbox=clutter,
                dimensions=np.ones((m, 3)), location=np.ones((m, 3)), rotation_y=np.zeros(m),
                score=rng.random(m),
            ),
        ]
    )  # fmt: skip
    # unique (frame, id, type)
    _, first = np.unique(np.stack([out.frame, out.track_id], 1), axis=0, return_index=True)
    return out.take(np.sort(first))


FIELDS = {
    "HOTA": ("HOTA", "HOTA"), "DetA": ("HOTA", "DetA"), "AssA": ("HOTA", "AssA"),
    "LocA": ("HOTA", "LocA"), "DetRe": ("HOTA", "DetRe"), "AssPr": ("HOTA", "AssPr"),
    "MOTA": ("CLEAR", "MOTA"), "MOTP": ("CLEAR", "MOTP"), "IDSW": ("CLEAR", "IDSW"),
    "CLR_FP": ("CLEAR", "CLR_FP"), "CLR_FN": ("CLEAR", "CLR_FN"), "Frag": ("CLEAR", "Frag"),
    "MT": ("CLEAR", "MT"), "ML": ("CLEAR", "ML"), "IDF1": ("Identity", "IDF1"),
    "IDTP": ("Identity", "IDTP"),
}  # fmt: skip


def _assert_parity(ours: dict, theirs: dict) -> None:
    for key, (metric, name) in FIELDS.items():
        value = np.mean(theirs[metric][name])
        assert ours[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key


@needs_kitti
def test_parity_with_trackeval_on_reference(tmp_path):
    seqmap = read_seqmap(KITTI / "splits" / "val.seqmap")
    labels, results = load_pairs(KITTI / "label_02", REFERENCE, seqmap)
    ours = evaluate_sequences(labels, results, seqmap, "car")
    theirs = _trackeval(KITTI / "label_02", results, seqmap, ["car"], tmp_path)
    _assert_parity(ours, theirs["car"])


@needs_kitti
def test_parity_with_trackeval_on_perturbed_tracks(tmp_path):
    seqmap = [
        s for s in read_seqmap(KITTI / "splits" / "all.seqmap") if s[0] in ("0004", "0011", "0017")
    ]
    rng = np.random.default_rng(1)
    labels = {seq: read_labels(KITTI / "label_02" / f"{seq}.txt") for seq, _ in seqmap}
    results = {seq: _perturbed_tracks(labels[seq], rng) for seq, _ in seqmap}
    theirs = _trackeval(KITTI / "label_02", results, seqmap, ["car", "pedestrian"], tmp_path)
    # compare on what TrackEval read: the files as written (4 decimals for 2D boxes)
    results = {s: read_results(tmp_path / "trackers/ours/data" / f"{s}.txt") for s, _ in seqmap}
    for cls in ("car", "pedestrian"):
        _assert_parity(evaluate_sequences(labels, results, seqmap, cls), theirs[cls])
