"""Golden fidelity check of the ``ab3dmot`` preset on two KITTI val sequences (real data).

The preset reproduces AB3DMOT's later code (per-class settings, no ego motion) on the whole
val split within 0.02 sAMOTA (``../shared/data/kitti/README.md``; README, "KITTI tracking").
Here sequences 0012 and 0013 (all three classes, 418 frames) are tracked as AB3DMOT runs
(raw logits, 2D boxes of the last matched detections) and evaluated at 3D IoU 0.25; the
figures are those of an independent re-implementation of AB3DMOT's tracker on the same
sequences. Update GOLDEN only together with the preset.
"""

import pytest
from shared_data import KITTI

from easypoly.config import load_config
from easypoly.datasets.kitti import read_labels
from easypoly.datasets.kitti.run import load_split_inputs, track_split
from easypoly.eval.kitti.mot import evaluate_class

SEQMAP = "0012 empty 000000 000078\n0013 empty 000000 000340\n"
#: class -> (sAMOTA, MOTA) in percent, IDS, FP, FN
GOLDEN = {
    "car": (53.53, 75.60, 0, 3, 38),
    "pedestrian": (71.95, 58.30, 0, 83, 319),
    "cyclist": (65.72, 83.96, 0, 42, 1),
}


@pytest.mark.kitti
def test_ab3dmot_preset_two_val_sequences(tmp_path):
    if not KITTI.is_dir():
        pytest.skip(f"KITTI data not found at {KITTI} (../shared is absent)")
    seqmap_path = tmp_path / "two.seqmap"
    seqmap_path.write_text(SEQMAP)
    inputs = load_split_inputs(
        KITTI / "detections" / "pointrcnn", seqmap_path, KITTI / "calib", score="raw"
    )
    results, run = track_split(load_config("ab3dmot"), inputs, None, box2d="detection")
    assert run.frames == 418
    seqmap = [(s, n) for s, n, _, _ in inputs]
    labels = {s: read_labels(KITTI / "label_02" / f"{s}.txt") for s, _ in seqmap}
    for cls, (samota, mota, ids, fp, fn) in GOLDEN.items():
        res = evaluate_class(labels, results, seqmap, cls, 0.25)
        assert 100 * res["sAMOTA"] == pytest.approx(samota, abs=0.01), cls
        assert 100 * res["MOTA"] == pytest.approx(mota, abs=0.01), cls
        assert (res["IDS"], res["FP"], res["FN"]) == (ids, fp, fn), cls
