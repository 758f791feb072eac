"""Golden KITTI accuracy check: the bundled ``kitti`` preset on the val split (real data).

Tracks the 11 val sequences (PointRCNN detections) as ``easypoly kitti track`` does by default
(scores in the detector's scale, the matched detections' 2D boxes) and evaluates them with the
KITTI 3D MOT protocol at 3D IoU 0.25, with the per-frame and with the track-level score column.
The figures must stay within a tolerance of the recorded ones (a regression check on accuracy,
not a timing). Update GOLDEN only together with the preset (the cross-validated preset's one
val run, then the hit-count change's: README, "KITTI tracking").
"""

import pytest
from shared_data import KITTI

from easypoly.config import load_config
from easypoly.datasets.kitti import read_labels
from easypoly.datasets.kitti.run import load_split_inputs, track_level_scores, track_split
from easypoly.eval.kitti.mot import evaluate_class

#: score column -> class -> (sAMOTA, MOTA) in percent, benchmarks/kitti_bench.py, kitti preset.
GOLDEN = {
    "frame": {"car": (92.31, 88.04), "pedestrian": (82.28, 73.07), "cyclist": (91.92, 83.75)},
    "track": {"car": (94.42, 88.04), "pedestrian": (82.67, 73.07), "cyclist": (95.30, 83.75)},
}
TOLERANCE = 0.5  # percentage points


@pytest.mark.kitti
def test_kitti_preset_val_figures():
    if not KITTI.is_dir():
        pytest.skip(f"KITTI data not found at {KITTI} (../shared is absent)")
    inputs = load_split_inputs(
        KITTI / "detections" / "pointrcnn", KITTI / "splits" / "val.seqmap", KITTI / "calib"
    )
    results, run = track_split(
        load_config("kitti"), inputs, None, box2d="detection", score_out="detector"
    )
    assert run.frames == 3908
    seqmap = [(s, n) for s, n, _, _ in inputs]
    labels = {s: read_labels(KITTI / "label_02" / f"{s}.txt") for s, _ in seqmap}
    columns = {"frame": results, "track": {s: track_level_scores(r) for s, r in results.items()}}
    for scores, golden in GOLDEN.items():
        for cls, (samota, mota) in golden.items():
            res = evaluate_class(labels, columns[scores], seqmap, cls, 0.25)
            assert 100 * res["sAMOTA"] == pytest.approx(samota, abs=TOLERANCE), (scores, cls)
            assert 100 * res["MOTA"] == pytest.approx(mota, abs=TOLERANCE), (scores, cls)
