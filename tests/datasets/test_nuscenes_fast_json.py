"""The numba fast path of the nuScenes JSON readers and writer (``datasets.nuscenes._scan``):
the same arrays as the reference path (orjson + per-record checks) on every file it accepts,
the reference path (and its messages) on every file it does not, and the writer's bytes."""

from __future__ import annotations

import json
import math
import random
import struct
import warnings

import numpy as np
import orjson
import pytest
from numba_switch import numba_enabled

from easypoly.boxes import Boxes
from easypoly.classes import CLASS_ID, NUSCENES_TRACKING_CLASSES
from easypoly.datasets.nuscenes import (
    load_split,
    read_detections,
    read_submission,
    submission_from_ground_truth,
    write_submission,
)
from easypoly.datasets.nuscenes import submission as submission_module
from easypoly.datasets.nuscenes._scan_file import ScannedFile, scan_file
from easypoly.datasets.nuscenes.detections import DETECTION_CLASSES
from easypoly.errors import InputError, InputWarning
from easypoly.sim import simulate_world
from easypoly.tracks import TrackBoxes

pytest.importorskip("numba")


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    w = simulate_world(tmp_path_factory.mktemp("fast") / "world", scenes=2, samples=6, seed=5)
    return w, load_split(w.dataroot, w.version, w.split)


def _bits(array: np.ndarray) -> bytes:
    return np.ascontiguousarray(array).tobytes()


def _same_boxes(a: Boxes, b: Boxes) -> None:
    for name in ("center", "size", "yaw", "velocity", "score", "label"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert _bits(x) == _bits(y), name  # bit for bit: -0.0 is not 0.0


def _both_detections(path, split, **kwargs):
    """(fast, reference) read_detections of one file, with every warning each gave."""
    results = []
    for on in (True, False):
        with numba_enabled(on), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results.append(
                (read_detections(path, split, **kwargs), [str(w.message) for w in caught])
            )
    return results


def _assert_same_detections(path, split, **kwargs):
    (fast, fast_warnings), (ref, ref_warnings) = _both_detections(path, split, **kwargs)
    assert fast_warnings == ref_warnings
    assert fast.dropped == ref.dropped and fast.meta == ref.meta and fast.missing == ref.missing
    assert list(fast.by_sample) == list(ref.by_sample)
    for token, boxes in ref.by_sample.items():
        _same_boxes(fast.by_sample[token], boxes)
    return fast


def _scanned(path) -> bool:
    """Whether the fast path reads the file (rather than handing it to the reference path)."""
    return isinstance(
        scan_file(path.read_bytes(), "detection_name", DETECTION_CLASSES), ScannedFile
    )


# --------------------------------------------------------------------------- numbers


def _parse(text: str) -> tuple[float, int]:
    from easypoly.datasets.nuscenes import _scan_number

    buf = np.frombuffer(text.encode() + b",", dtype=np.uint8)
    value, end, status = _scan_number.parse_number(buf, 0)
    assert status < 0 or end == len(text), text
    return value, status


EDGE_NUMBERS = [
    "0", "-0", "0.0", "-0.0", "1", "-1", "1e-05", "1E+2", "1e2", "2.5e-3", "0.1", "0.3",
    "1234.5678901234567", "269.13749214527235", "0.7071067811865476", "-0.058316689543755386",
    "9007199254740993", "9007199254740992", "9007199254740995", "18014398509481985",
    "1.7976931348623157e308", "2.2250738585072014e-308", "4.9406564584124654e-324",
    "1e-400", "1e400", "123456789012345678901234567890", "0.000000000000000000001234",
    "1e22", "1e23", "8.98846567431158e307", "5e-324", "9999999999999999999", "0.5",
    "1.00000000000000011102230246251565404236316680908203125", "7.2057594037927933e16",
]  # fmt: skip


@pytest.mark.parametrize("text", EDGE_NUMBERS)
def test_numbers_are_converted_as_float_does(text):
    value, status = _parse(text)
    assert status in (0, 1)
    if status == 0:  # 1: left to float() by the reader
        assert struct.pack("<d", value) == struct.pack("<d", float(text)), text


def test_random_numbers_are_converted_as_float_does():
    rng = random.Random(7)
    undecided = 0
    texts = []
    for _ in range(20000):
        digits = "".join(rng.choice("0123456789") for _ in range(rng.randint(1, 19)))
        digits = digits.lstrip("0") or "0"
        cut = rng.randint(0, len(digits))
        text = digits[:cut] + ("." + digits[cut:] if cut < len(digits) else "")
        text = ("0" + text) if text.startswith(".") else text
        if rng.random() < 0.3:
            text += f"e{rng.randint(-330, 310)}"
        texts.append(("-" if rng.random() < 0.5 else "") + text)
    texts += [repr(x) for x in np.random.default_rng(3).uniform(-500, 500, 5000).tolist()]
    texts += [repr(x) for x in np.random.default_rng(4).lognormal(0, 30, 5000).tolist()]
    for text in texts:
        value, status = _parse(text)
        assert status in (0, 1), text
        if status == 1:
            undecided += 1
            continue
        assert struct.pack("<d", value) == struct.pack("<d", float(text)), text
    assert undecided < len(texts) // 50  # subnormals and overflows only, essentially


@pytest.mark.parametrize("text", ["01", "1.", ".5", "-", "1e", "1e+", "+1", "0x1", "--1"])
def test_malformed_numbers_are_refused(text):
    from easypoly.datasets.nuscenes import _scan_number

    buf = np.frombuffer(text.encode() + b"]", dtype=np.uint8)
    _, end, status = _scan_number.parse_number(buf, 0)
    assert status == -1 or end != len(text)  # "01" stops after the 0: the reader refuses the 1


# --------------------------------------------------------------------------- detections


def test_simulated_world_is_read_by_the_fast_path_identically(world):
    w, split = world
    assert _scanned(w.detections_path)
    fast = _assert_same_detections(w.detections_path, split)
    assert sum(map(len, fast.by_sample.values())) > 100


def _record(token, name="car", **fields):
    record = {
        "sample_token": token,
        "translation": [1.0, 2.0, 0.5],
        "size": [1.8, 4.0, 1.5],
        "rotation": [math.cos(0.2), 0.0, 0.0, math.sin(0.2)],
        "velocity": [1.0, -0.5],
        "detection_name": name,
        "detection_score": 0.7,
        "attribute_name": "vehicle.moving",
    }
    record.update(fields)
    return record


def _edge_results(split) -> dict:
    t = split.sample_tokens
    no_attribute = _record(t[2], "pedestrian")
    del no_attribute["attribute_name"]
    reordered = dict(reversed(list(_record(t[2], "bicycle").items())))
    return {
        t[0]: [],  # an empty sample
        t[1]: [
            _record(t[1], translation=[1e-05, -0.0, 3], size=[1, 2, 3e0], velocity=[-0.0, 0]),
            _record(t[1], "barrier", rotation=[1, 0, 0, 0], detection_score=1e-05),
            _record(t[1], "truck", attribute_name="véhicule.arrêté ✓", detection_score=1),
            _record(t[1], "bus", extra={"nested": [1, 2.5, None, True, {"a": "b"}]}, n=None),
            _record(t[1], translation=[269.13749214527235, 1234.5678901234567, -1e-300]),
        ],
        t[2]: [no_attribute, reordered, _record(t[2], "motorcycle", detection_score=0)],
        t[3]: [_record(t[3], "trailer", velocity=[12345678901234567890, 1.5])],
    }


@pytest.mark.parametrize(
    "dump",
    [
        lambda d: json.dumps(d),
        lambda d: json.dumps(d, indent=2),
        lambda d: json.dumps(d, ensure_ascii=False, separators=(",", ":")),
        lambda d: json.dumps(d, indent="\t").replace("\n", "\r\n"),
        lambda d: " \n" + json.dumps(d, indent=1, sort_keys=True) + "\n\n",
        lambda d: orjson.dumps(d).decode(),
    ],
    ids=["stdlib", "indented", "unicode", "tabs-crlf", "sorted-padded", "orjson"],
)
def test_hand_made_edge_cases_are_read_identically(world, tmp_path, dump):
    _, split = world
    meta = {"use_lidar": True, "note": 'ünïcode \u2713 and a "sample_token" mention'}
    path = tmp_path / "d.json"
    path.write_text(dump({"results": _edge_results(split), "meta": meta}), encoding="utf-8")
    assert _scanned(path)
    fast = _assert_same_detections(path, split)
    assert fast.dropped == {"barrier": 1}
    t = split.sample_tokens
    assert len(fast.by_sample[t[0]]) == 0
    assert _bits(fast.by_sample[t[1]].center[0]) == _bits(np.array([1e-05, -0.0, 3.0]))
    assert fast.by_sample[t[3]].velocity[0, 0] == float(12345678901234567890)


def test_files_the_fast_path_hands_over_read_the_same(world, tmp_path):
    _, split = world
    t = split.sample_tokens
    cases = {
        "escaped token": json.dumps({"meta": {}, "results": {t[0]: [_record(t[0])]}}).replace(
            f'"sample_token": "{t[0][0]}', f'"sample_token": "\\u00{ord(t[0][0]):02x}', 1
        ),
        "escaped key": json.dumps({"meta": {}, "results": {t[0]: [_record(t[0])]}}).replace(
            '"size"', '"si\\u007ae"'
        ),
        "foreign sample": json.dumps({"meta": {}, "results": {"x": [_record("x")]}}),
    }
    for name, text in cases.items():
        path = tmp_path / "d.json"
        path.write_text(text)
        assert not _scanned(path) or name == "foreign sample", name
        _assert_same_detections(path, split, ignore_other_samples=True)


BAD = [
    ({"translation": [1.0, float("nan"), 0.0]}, "non-finite"),
    ({"size": [1.0, 0.0, 1.0]}, "positive"),
    ({"rotation": [0.0, 0.0, 0.0, 0.0]}, "zero norm"),
    ({"detection_name": "spaceship"}, "unknown detection_name"),
    ({"detection_score": 1.5}, "outside"),
    ({"velocity": [1.0, 10**400]}, "non-finite"),
    ({"translation": [1.0, True, 0.0]}, "non-numeric"),
    ({"sample_token": "other"}, "differs from its key"),
]


@pytest.mark.parametrize(("fields", "message"), BAD)
def test_errors_are_the_reference_readers(world, tmp_path, fields, message):
    _, split = world
    t = split.sample_tokens
    results = {t[0]: [_record(t[0])], t[1]: [_record(t[1]), _record(t[1], **fields)]}
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"meta": {}, "results": results}))
    errors = []
    for on in (True, False):
        with numba_enabled(on), pytest.raises(InputError, match=message) as error:
            read_detections(path, split)
        errors.append(str(error.value))
    assert errors[0] == errors[1] and f"sample {t[1]} record 1" in errors[0]


def test_truncated_and_invalid_files_are_the_reference_readers_errors(world, tmp_path):
    w, split = world
    text = w.detections_path.read_bytes()
    path = tmp_path / "d.json"
    for broken in (text[: len(text) // 2], text[:-1], text + b"x", text.replace(b"],", b"],,", 1)):
        path.write_bytes(broken)
        messages = []
        for on in (True, False):
            with numba_enabled(on), pytest.raises(InputError) as error:
                read_detections(path, split)
            messages.append(str(error.value))
        assert messages[0] == messages[1] and "invalid JSON" in messages[0]


# --------------------------------------------------------------------------- submissions


def _tracks(split, seed=0) -> dict[str, TrackBoxes]:
    rng = np.random.default_rng(seed)
    out = {}
    next_id = 0
    labels = [CLASS_ID[c] for c in NUSCENES_TRACKING_CLASSES]
    for k, token in enumerate(split.sample_tokens):
        n = 0 if k % 3 == 0 else int(rng.integers(1, 6))
        boxes = Boxes.from_arrays(
            center=rng.normal(size=(n, 3)) * 50,
            size=rng.uniform(0.5, 5, (n, 3)),
            yaw=rng.uniform(-np.pi, np.pi, n),
            velocity=np.where(rng.random((n, 2)) < 0.2, -0.0, rng.normal(size=(n, 2))),
            score=rng.uniform(size=n),
            label=rng.choice(labels, n),
        )
        out[token] = TrackBoxes(boxes, np.arange(next_id, next_id + n, dtype=np.int64))
        next_id += n - 1  # ids go on across samples
    return out


def test_writer_kernel_writes_the_python_writers_bytes(world, tmp_path):
    w, split = world
    for tracks in (_tracks(split, 1), submission_from_ground_truth(w.dataroot, w.version, split)):
        files = []
        for on in (True, False):
            with numba_enabled(on):
                path = write_submission(tmp_path / f"t{on}.json", split, tracks, config={"a": 1})
            files.append(path.read_bytes())
        assert files[0] == files[1]
    empty = {}
    with numba_enabled(True):
        a = write_submission(tmp_path / "e1.json", split, empty).read_bytes()
    with numba_enabled(False):
        b = write_submission(tmp_path / "e2.json", split, empty).read_bytes()
    assert a == b and json.loads(a)["results"][split.sample_tokens[0]] == []


def test_writer_kernel_in_small_pieces_writes_the_same_bytes(world, tmp_path, monkeypatch):
    """The kernel writes a few thousand samples per piece: pieces of a few records, and of
    more records than one sample holds, give the bytes of one piece."""
    from easypoly.datasets.nuscenes import submission_json

    _, split = world
    tracks = _tracks(split, 3)
    with numba_enabled(True):
        whole = write_submission(tmp_path / "whole.json", split, tracks).read_bytes()
        for records in (1, 7, 10**6):
            monkeypatch.setattr(submission_json, "_PIECE_RECORDS", records)
            path = write_submission(tmp_path / f"p{records}.json", split, tracks)
            assert path.read_bytes() == whole


def test_submission_reader_parity(world, tmp_path):
    _, split = world
    path = write_submission(tmp_path / "t.json", split, _tracks(split, 2))
    data = json.loads(path.read_text())
    variants = {"written": path.read_text(), "indented": json.dumps(data, indent=2)}
    first = next(t for t in split.sample_tokens if data["results"][t])
    data["results"][first][0]["tracking_id"] = 12345  # an integer id
    data["results"][first][0]["num_pts"] = 7  # an optional field
    variants["integer id"] = json.dumps(data)
    for name, text in variants.items():
        path.write_text(text)
        assert isinstance(
            scan_file(path.read_bytes(), "tracking_name", NUSCENES_TRACKING_CLASSES, with_ids=True),
            ScannedFile,
        ), name
        subs = []
        for on in (True, False):
            with numba_enabled(on):
                subs.append(read_submission(path, split))
        fast, ref = subs
        assert fast.id_names == ref.id_names and fast.meta == ref.meta, name
        for token, tracks in ref.by_sample.items():
            _same_boxes(fast.by_sample[token].boxes, tracks.boxes)
            assert np.array_equal(fast.by_sample[token].ids, tracks.ids)


def test_submission_errors_are_the_reference_readers(world, tmp_path):
    _, split = world
    path = write_submission(tmp_path / "t.json", split, _tracks(split, 3))
    data = json.loads(path.read_text())
    first = next(t for t in split.sample_tokens if len(data["results"][t]) > 1)
    data["results"][first][1]["tracking_id"] = data["results"][first][0]["tracking_id"]
    del data["results"][split.sample_tokens[-1]]
    for edit in ({}, {"extra": []}):  # a repeated id and a missing sample; a foreign sample too
        path.write_text(json.dumps({**data, "results": {**data["results"], **edit}}))
        errors = []
        for on in (True, False):
            with numba_enabled(on), pytest.raises(InputError) as error:
                read_submission(path, split)
            errors.append(str(error.value))
        assert errors[0] == errors[1]


def test_foreign_result_samples_warn_once(world, tmp_path):
    _, split = world
    path = write_submission(tmp_path / "t.json", split, _tracks(split, 4))
    data = json.loads(path.read_text())
    data["results"]["elsewhere"] = []
    path.write_text(json.dumps(data))
    for on in (True, False):
        with numba_enabled(on), pytest.warns(InputWarning, match="1 result samples") as caught:
            read_submission(path, split, ignore_other_samples=True)
        assert len([w for w in caught if issubclass(w.category, InputWarning)]) == 1
    assert submission_module.MAX_BOXES_PER_SAMPLE == 500


# --------------------------------------------------------------------------- two threads


@pytest.fixture
def two_threads(monkeypatch):
    """Large-file reading in two halves, for small files: every results object is split."""
    from easypoly.datasets.nuscenes import _scan_threads

    monkeypatch.setattr(_scan_threads, "PARALLEL_BYTES", 0)
    monkeypatch.setattr(_scan_threads, "_threads", lambda: 2)
    return _scan_threads


def test_two_threads_read_what_one_reads(world, two_threads):
    w, split = world
    assert two_threads._split_point(w.detections_path.read_bytes(), 0) is not None
    _assert_same_detections(w.detections_path, split)


def test_a_wrong_guess_of_the_second_half_changes_nothing(world, two_threads, monkeypatch):
    w, split = world
    raw = w.detections_path.read_bytes()
    inside_a_record = raw.index(b'"size"', len(raw) // 2)
    for guess in (inside_a_record, inside_a_record + 3, len(raw) - 10):
        monkeypatch.setattr(two_threads, "_split_point", lambda raw, start, g=guess: g)
        _assert_same_detections(w.detections_path, split)


def test_an_error_in_the_second_half_is_the_reference_readers(world, two_threads, tmp_path):
    w, split = world
    data = json.loads(w.detections_path.read_text())
    token = split.sample_tokens[-1]
    data["results"][token][-1]["size"] = [1.0, -1.0, 1.0]
    path = tmp_path / "d.json"
    path.write_text(json.dumps(data, separators=(",", ":")))
    errors = []
    for on in (True, False):
        with numba_enabled(on), pytest.raises(InputError, match="positive") as error:
            read_detections(path, split)
        errors.append(str(error.value))
    assert errors[0] == errors[1] and token in errors[0]
