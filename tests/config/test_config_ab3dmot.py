"""The ``ab3dmot`` preset holds AB3DMOT's settings (its later code, KITTI, PointRCNN):
AB3DMOT_libs/model.py get_param, kalman_filter.py, matching.py, dist_metrics.py."""

from __future__ import annotations

import numpy as np

from easypoly.config import load_config, preset_names
from easypoly.config.schema import for_class

CLASSES = ("car", "pedestrian", "cyclist")
#: class -> (algorithm, metric, threshold as AB3DMOT states it, min_hits, max_age)
AB3DMOT = {
    "car": ("hungar", "giou_3d", -0.2, 3, 2),
    "pedestrian": ("greedy", "giou_3d", -0.4, 1, 4),
    "cyclist": ("hungar", "dist_3d", 2.0, 3, 4),
}
OUR_MATCHER = {"hungar": "dto", "greedy": "greedy"}  # Hungarian, then the threshold
OUR_METRIC = {"giou_3d": "giou_3d", "dist_3d": "d_center_3d"}


def test_preset_loads_with_ab3dmot_association_and_lifecycle():
    assert "ab3dmot" in preset_names()
    c = load_config("ab3dmot")
    assert c.classes == CLASSES
    assert not c.association.stage2.enabled and c.association.stage1.gate_distance >= 1e5
    for name, (algm, metric, thres, min_hits, max_age) in AB3DMOT.items():
        kw = c.association.kwargs(name)
        assert kw["matcher"] == OUR_MATCHER[algm] and kw["metric"] == OUR_METRIC[metric]
        # affinity >= thres kept; our cost 1 - GIoU, or the distance itself
        assert kw["threshold"] == (1.0 - thres if metric == "giou_3d" else thres)
        life = c.lifecycle.params(name)
        assert (life.min_hit, life.max_age) == (min_hits, max_age)
        assert life.punish_num == max_age - 1  # output while time_since_update < max_age
        assert life.warmup and life.tentative_death == "max_age"
        assert life.update_mode == "detection" and life.decay == 1.0
        assert life.death_threshold == -np.inf
    assert for_class(c.association.matcher, "pedestrian") == "greedy"
    # no score filter (score_threshold -10000), no NMS, raw scores
    assert c.preprocess.score_threshold.get("car") == -np.inf
    assert not c.preprocess.nms.enabled and c.preprocess.score_transform == "none"
    assert c.filter.flip_heading and not c.filter.dmm.enabled


def test_preset_filter_is_ab3dmot_kalman_filter():
    """filterpy defaults R = Q = P = I; Q x 0.01 and P x 1000 on the velocities, P x 10; state
    x, y, z (bottom), theta, l, w, h, vx, vy, vz, velocities in m per frame (ours m/s: x 10)."""
    c = load_config("ab3dmot")
    for name in CLASSES:
        model = c.motion.build(name)
        assert model.name == "cv_box" and not model.measure_velocity
        assert model.z_ref_offset == 0.5
        per_frame = np.diag([1, 1, 10, 10, 1, 1, 10, 1, 1, 1])  # our velocity = 10 x its
        x, P = model.init_state(np.zeros((1, 7)) + [0, 0, 0, 1, 1, 1, 0])
        ab_q = np.diag([1, 1, 0.01, 0.01, 1, 1, 0.01, 1, 1, 1])
        ab_p0 = np.diag([10, 10, 1e4, 1e4, 10, 10, 1e4, 10, 10, 10])
        np.testing.assert_allclose(model.Q(x, 0.1)[0], per_frame @ ab_q @ per_frame)
        np.testing.assert_allclose(P[0], per_frame @ ab_p0 @ per_frame)
        np.testing.assert_allclose(model.R, np.eye(7))
