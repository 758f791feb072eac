"""Matching, thresholds and per-threshold metrics of one class against the devkit's
``TrackingEvaluation.accumulate`` (motmetrics underneath) on generated frame sequences.

Positions sit on a coarse grid far from the origin, so that pairs fall exactly on the 2 m gate,
boxes coincide (sklearn's distance rounding shows), assignments tie and previous matches compete;
scores take few values, so thresholds repeat. Both the numba and the numpy paths are checked.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("nuscenes")
pytest.importorskip("motmetrics")

from easypoly import _numba  # noqa: E402
from easypoly.eval.nuscenes.fast import THRESHOLD_METRICS, class_metric_data  # noqa: E402
from easypoly.eval.nuscenes.fast_boxes import BoxTable  # noqa: E402

ORIGIN = np.array([1234.5, -987.25])


@st.composite
def sequences(draw):
    """(frames per scene, GT rows, result rows); rows are (scene, frame, id, x, y, score)."""
    n_scenes = draw(st.integers(1, 2))
    gt, pred = [], []
    frames = []
    for s in range(n_scenes):
        n_frames = draw(st.integers(2, 7))
        frames.append(n_frames)
        n_obj = draw(st.integers(1, 5))
        start = [draw(st.integers(-6, 6)) * 0.5 for _ in range(2 * n_obj)]
        hyp_of = list(range(n_obj))
        for f in range(n_frames):
            for o in range(n_obj):
                if draw(st.integers(0, 9)) < 2:
                    continue  # object absent in this frame
                x = start[2 * o] + 0.5 * f
                y = start[2 * o + 1]
                gt.append((s, f, o, x, y, -1.0))
                if draw(st.integers(0, 9)) < 2:
                    hyp_of[o] = draw(st.integers(0, n_obj + 2))  # switch / reuse ids
                if draw(st.integers(0, 9)) < 8:
                    dx = draw(st.sampled_from([0.0, 0.0, 0.5, -0.5, 1.0, 1.5, 2.0]))
                    dy = draw(st.sampled_from([0.0, 0.0, 0.5, -1.0, 2.0]))
                    score = draw(st.sampled_from([0.2, 0.5, 0.5, 0.9]))
                    pred.append((s, f, hyp_of[o], x + dx, y + dy, score))
            for _ in range(draw(st.integers(0, 2))):
                x = draw(st.integers(-6, 6)) * 0.5
                y = draw(st.integers(-6, 6)) * 0.5
                pred.append(
                    (s, f, 100 + draw(st.integers(0, 3)), x, y, draw(st.sampled_from([0.1, 0.5])))
                )
    # One box per id and frame, as the devkit requires.
    seen, unique_pred = set(), []
    for row in pred:
        if (row[0], row[1], row[2]) not in seen:
            seen.add((row[0], row[1], row[2]))
            unique_pred.append(row)
    return frames, gt, unique_pred


def _devkit_md(frames, gt, pred):
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.common.utils import center_distance
    from nuscenes.eval.tracking.algo import TrackingEvaluation
    from nuscenes.eval.tracking.data_classes import TrackingBox

    cfg = config_factory("tracking_nips_2019")

    def tracks(rows, prefix):
        out = {}
        for s, n in enumerate(frames):
            out[f"scene{s}"] = defaultdict(list, {f: [] for f in range(n)})
        for s, f, i, x, y, score in rows:
            out[f"scene{s}"][f].append(
                TrackingBox(
                    sample_token=f"{s}-{f}",
                    translation=(ORIGIN[0] + x, ORIGIN[1] + y, 0.0),
                    tracking_id=f"{prefix}{i}",
                    tracking_name="car",
                    tracking_score=float(score),
                )
            )
        return out

    ev = TrackingEvaluation(
        tracks(gt, "o"),
        tracks(pred, "h"),
        "car",
        center_distance,
        2.0,
        cfg.min_recall,
        40,
        cfg.metric_worst,
        verbose=False,
    )
    return ev.accumulate()


def _table(frames, rows):
    offset = np.cumsum([0] + frames)
    ids: dict = {}
    track = [ids.setdefault((s, i), len(ids)) for s, _, i, *_ in rows]
    frame = [offset[s] + f for s, f, *_ in rows]
    order = np.argsort(frame, kind="stable")
    xy = np.array([[ORIGIN[0] + r[3], ORIGIN[1] + r[4]] for r in rows], dtype=np.float64)
    return BoxTable(
        frame=np.array(frame, dtype=np.int64)[order],
        xy=np.ascontiguousarray(xy.reshape(-1, 2)[order]),
        label=np.zeros(len(rows), dtype=np.int64),
        track=np.array(track, dtype=np.int64)[order],
        score=np.array([r[5] for r in rows], dtype=np.float64)[order],
    )


def _same(a, b) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-9


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sequences())
def test_class_metrics_match_devkit(data):
    frames, gt, pred = data
    md = _devkit_md(frames, gt, pred)
    for compiled in (True, False):
        _numba._state["enabled"] = None if compiled else False
        try:
            mine = class_metric_data(_table(frames, gt), _table(frames, pred))
        finally:
            _numba._state["enabled"] = None
        for key in ("confidence", "recall_hypo", *THRESHOLD_METRICS):
            ref = np.asarray(md.get_metric(key), dtype=np.float64)
            bad = [
                (i, r, m)
                for i, (r, m) in enumerate(zip(ref, mine[key], strict=True))
                if not _same(r, m)
            ]
            assert not bad, (key, compiled, bad[:5])


@pytest.mark.parametrize("use_numba", [False, True])
def test_a_threshold_above_every_result_misses_everything(use_numba):
    """At a threshold no result reaches, every ground-truth box is a miss and nothing is a
    false positive, on both paths (the numba path once indexed an empty distance buffer)."""
    from numba_switch import numba_enabled

    from easypoly.eval.nuscenes.fast_match import MISS, accumulate

    gt = BoxTable(
        frame=np.array([0, 1]), xy=np.zeros((2, 2)), label=np.zeros(2, int),
        track=np.array([0, 0]), score=np.full(2, -1.0),
    )  # fmt: skip
    pred = BoxTable(
        frame=np.array([0, 1]), xy=np.full((2, 2), 0.1), label=np.zeros(2, int),
        track=np.array([0, 0]), score=np.array([0.3, 0.3]),
    )  # fmt: skip
    with numba_enabled(use_numba):
        acc = accumulate(gt, pred, np.array([0.5]))
    assert acc.status.tolist() == [[MISS, MISS]] and acc.false_positives.tolist() == [0]
