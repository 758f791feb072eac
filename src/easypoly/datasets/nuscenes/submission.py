"""nuScenes tracking submissions: writing (what the official evaluation accepts) and perfect
submissions built from the ground truth (for tests); reading them back: ``submission_reader``."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import yaml

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID, NUSCENES_TRACKING_CLASSES, class_names
from easypoly.datasets.nuscenes._json import gc_paused
from easypoly.datasets.nuscenes.annotations import load_ground_truth
from easypoly.datasets.nuscenes.records import sample_offsets
from easypoly.datasets.nuscenes.submission_json import _submission_json
from easypoly.datasets.nuscenes.tables import Split, load_split
from easypoly.errors import InputError, InputWarning
from easypoly.io_utils import OutputSet
from easypoly.tracks import TrackBoxes

#: The official evaluation rejects samples with more boxes than this.
MAX_BOXES_PER_SAMPLE = 500

#: ``meta`` written when none is given.
DEFAULT_META: dict[str, bool] = {
    "use_camera": False,
    "use_lidar": True,
    "use_radar": False,
    "use_map": False,
    "use_external": False,
}

_TRACKING_IDS = np.array([CLASS_ID[n] for n in NUSCENES_TRACKING_CLASSES])


def config_path_for(results_path: str | os.PathLike[str]) -> Path:
    """Where a results file's resolved config goes: ``tracks.json`` -> ``tracks.config.yaml``."""
    return Path(results_path).with_suffix(".config.yaml")


def _check_sample_tracks(token: str, tracks: TrackBoxes) -> None:
    """Raise for the first problem of one sample's tracks (NaN/inf, size, class, duplicate id)."""
    b = tracks.boxes
    finite = (
        np.isfinite(b.center).all(1)
        & np.isfinite(b.size).all(1)
        & np.isfinite(b.yaw)
        & np.isfinite(b.velocity).all(1)
        & np.isfinite(b.score)
    )
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise InputError(f"sample {token} track row {i} (id {tracks.ids[i]}): NaN or inf value")
    if (b.size <= 0).any():
        i = int(np.flatnonzero((b.size <= 0).any(1))[0])
        raise InputError(f"sample {token} track row {i} (id {tracks.ids[i]}): non-positive size")
    bad = ~np.isin(b.label, _TRACKING_IDS)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        label = int(b.label[i])
        known = class_names()
        name = known[label] if 0 <= label < len(known) else str(label)
        raise InputError(
            f"sample {token} track row {i} (id {tracks.ids[i]}): class {name!r} is not a "
            f"nuScenes tracking class ({', '.join(NUSCENES_TRACKING_CLASSES)})"
        )
    unique, counts = np.unique(tracks.ids, return_counts=True)
    if (counts > 1).any():
        raise InputError(
            f"sample {token}: tracking id {int(unique[counts > 1][0])} appears "
            f"{int(counts[counts > 1][0])} times (one box per id per frame)"
        )


def _first_bad_sample(sample: np.ndarray, ids: np.ndarray, boxes: Boxes) -> int | None:
    """Index of the first sample with a NaN/inf, non-positive size, non-tracking class or
    repeated id, or None; ``sample`` (N,) is each row's (non-decreasing) sample index."""
    bad = ~(
        np.isfinite(boxes.center).all(1)
        & np.isfinite(boxes.size).all(1)
        & np.isfinite(boxes.yaw)
        & np.isfinite(boxes.velocity).all(1)
        & np.isfinite(boxes.score)
    )
    bad |= (boxes.size <= 0).any(1) | ~np.isin(boxes.label, _TRACKING_IDS)
    order = np.lexsort((ids, sample))
    same = (sample[order][1:] == sample[order][:-1]) & (ids[order][1:] == ids[order][:-1])
    bad[order[1:][same]] = True
    return int(sample[np.argmax(bad)]) if bad.any() else None


def _top_scores(score: np.ndarray, offsets: np.ndarray, max_boxes: int) -> np.ndarray:
    """Boolean mask keeping, in each sample (rows ``offsets[s]:offsets[s + 1]``), the
    ``max_boxes`` highest scores (ties: the earlier row)."""
    keep = np.ones(score.shape[0], dtype=bool)
    counts = np.diff(offsets)
    for s in np.flatnonzero(counts > max_boxes).tolist():
        a, b = int(offsets[s]), int(offsets[s + 1])
        keep[a:b] = False
        keep[a + np.argsort(-score[a:b], kind="stable")[:max_boxes]] = True
    return keep


def _yaml_text(config: dict) -> str:
    """YAML of a config dict (tuples and numpy values become plain lists and numbers)."""
    return yaml.safe_dump(_plain(config), sort_keys=False)


def _plain(value: object) -> object:
    """Plain YAML-ready data; floats stay as they are (a JSON round trip would turn the
    thresholds' -inf into null, which does not reload)."""
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_submission(
    path: str | os.PathLike[str],
    split: Split,
    tracks: dict[str, TrackBoxes],
    meta: dict | None = None,
    config: dict | None = None,
    *,
    max_boxes: int = MAX_BOXES_PER_SAMPLE,
) -> Path:
    """Write a tracking submission for every sample of ``split`` (absent samples: empty lists).

    Checks before writing anything: sample tokens in the split, only the 7 tracking classes,
    one box per tracking id per sample, no NaN/inf, positive sizes; keeps the ``max_boxes``
    highest-scoring boxes of a sample. Writes atomically; ``config`` (the resolved config), when
    given, goes to :func:`config_path_for` beside it, the two renamed into place together
    (:class:`~easypoly.io_utils.OutputSet`). Returns the path written.
    """
    path = Path(path)
    index = split.sample_index
    foreign = [token for token in tracks if token not in index]
    if foreign:
        raise InputError(f"tracks for sample {foreign[0]}, which is not in split {split.name!r}")
    tokens = split.sample_tokens
    present = [tracks.get(token) for token in tokens]
    parts = [t for t in present if t is not None and len(t)]
    counts = [0 if t is None else len(t) for t in present]
    offsets = sample_offsets(counts)
    if parts:
        boxes = Boxes.concat([t.boxes for t in parts])
        ids = np.concatenate([t.ids for t in parts])
    else:
        boxes, ids = Boxes.empty(), np.zeros(0, dtype=np.int64)
    first = _first_bad_sample(np.repeat(np.arange(len(tokens)), counts), ids, boxes)
    if first is not None:
        _check_sample_tracks(tokens[first], present[first])
        raise InputError(f"sample {tokens[first]}: invalid tracks")  # not reached
    all_tracks = TrackBoxes(boxes, ids)
    keep = _top_scores(boxes.score, offsets, max_boxes)
    if not keep.all():
        _warn_capped(path, tokens, np.diff(offsets), max_boxes)
        all_tracks = all_tracks.take(keep)
        offsets = np.concatenate([[0], np.cumsum(keep)])[offsets]
    config_text = None if config is None else _yaml_text(config)
    meta = DEFAULT_META if meta is None else meta
    # the submission and its config become visible together (io_utils.OutputSet): an
    # interrupted run never leaves new tracks beside the previous run's config
    with gc_paused(), OutputSet() as outputs:
        data = _submission_json(meta, tokens, offsets, all_tracks)
        outputs.write_bytes(path, data, desc=f"writing {path.name}")
        if config_text is not None:
            outputs.write_text(config_path_for(path), config_text)
        outputs.commit()
    return path


def _warn_capped(path: Path, tokens: list[str], counts: np.ndarray, max_boxes: int) -> None:
    over = np.flatnonzero(counts > max_boxes)
    warnings.warn(
        f"{path}: {len(over)} samples have more than {max_boxes} tracked boxes (the "
        f"evaluation's limit; most: {int(counts.max())} in sample {tokens[int(np.argmax(counts))]}"
        f"); only the {max_boxes} highest-scoring of each are written, "
        f"{int((counts[over] - max_boxes).sum())} boxes left out",
        InputWarning,
        stacklevel=3,
    )


def submission_from_ground_truth(
    dataroot: str | os.PathLike[str],
    version: str,
    split: str | Split,
    *,
    visible_only: bool = True,
) -> dict[str, TrackBoxes]:
    """Perfect tracks from ``sample_annotation``: one id per instance token (numbered in order of
    first appearance), the devkit's category -> tracking-class mapping, score 1, the devkit's
    centred-difference velocity (0 where it has none).

    ``visible_only`` drops annotations with no lidar or radar points, which the evaluation
    removes from the ground truth (a submission keeping them would score them as false positives).
    """
    if not isinstance(split, Split):
        split = load_split(dataroot, version, split)
    id_of: dict[str, int] = {}
    out: dict[str, TrackBoxes] = {}
    for token, frame in load_ground_truth(split).items():
        keep = frame.num_pts > 0 if visible_only else np.ones(len(frame.boxes), dtype=bool)
        boxes = frame.boxes.take(keep)
        boxes = boxes.replace(velocity=np.nan_to_num(boxes.velocity, nan=0.0))
        ids = [
            id_of.setdefault(inst, len(id_of))
            for inst, k in zip(frame.instance_tokens, keep, strict=True)
            if k
        ]
        out[token] = TrackBoxes(boxes, np.array(ids, dtype=np.int64))
    return out


def warm_up_io() -> float:
    """Compile (or load from numba's cache) the kernels of the JSON fast paths (the readers'
    scanner, the writer's assembler) on a tiny file; the seconds it took (0 without numba)."""
    import time

    from easypoly import _numba
    from easypoly.datasets.nuscenes._scan_file import scan_file
    from easypoly.datasets.nuscenes.detections import DETECTION_CLASSES

    if not _numba.enabled():
        return 0.0
    start = time.perf_counter()
    record = (
        b'{"sample_token":"t","translation":[1.5,-2,3e0],"size":[1,1,0.12345678901234567],'
        b'"rotation":[1,0,0,0],"velocity":[0,0],"NAME":"car","SCORE":0.5,"ID":"1",'
        b'"attribute_name":"","x":[null,true,{"a":1.0}]}'
    )
    for name, names in (("detection", DETECTION_CLASSES), ("tracking", NUSCENES_TRACKING_CLASSES)):
        text = record.replace(b"NAME", f"{name}_name".encode()).replace(
            b"SCORE", f"{name}_score".encode()
        )
        text = text.replace(b"ID", b"tracking_id" if name == "tracking" else b"other")
        scan_file(b'{"meta":{},"results":{"t":[' + text + b"]}}", f"{name}_name", names,
                  with_ids=name == "tracking")  # fmt: skip
    tracks = TrackBoxes(
        Boxes.from_arrays(center=[[0.0, 0.0, 0.0]], size=[[1.0, 1.0, 1.0]], yaw=[0.0],
                          velocity=[[0.0, 0.0]], score=[0.5], label=[CLASS_ID["car"]]),
        np.zeros(1, dtype=np.int64),
    )  # fmt: skip
    b"".join(_submission_json(DEFAULT_META, ["t"], np.array([0, 1]), tracks))
    return time.perf_counter() - start
