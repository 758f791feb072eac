"""Killing `easypoly kitti track`: while tracking, the results folder is left as it was; while
renaming the new results into it, the folder is marked INCOMPLETE and `kitti eval` refuses it
until a run completes; no temporaries are left behind."""

from __future__ import annotations

import signal
import sys

import pytest
from faults import finish, marks_of, start, temporaries, wait_for
from test_kitti_command import _write_world

from easypoly.cli import main
from easypoly.datasets.kitti.run import INCOMPLETE_MARKER

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the fault runner reads /proc"
)

OLD = {"0000.txt": "old results\n", "config.yaml": "old: config\n", "notes.md": "mine\n"}


@pytest.fixture
def kitti(tmp_path):
    _write_world(tmp_path, n_frames=12)
    out = tmp_path / "out"
    out.mkdir()
    for name, text in OLD.items():
        (out / name).write_text(text)
    return tmp_path


def track_args(root) -> list[str]:
    return [
        "kitti", "track", "--detections", str(root / "det"), "--seqmap", str(root / "seqmap"),
        "--calib", str(root / "calib"), "--out", str(root / "out"), "--quiet",
    ]  # fmt: skip


def eval_args(root) -> list[str]:
    return [
        "kitti", "eval", "--labels", str(root / "labels"), "--results", str(root / "out"),
        "--seqmap", str(root / "seqmap"), "--no-hota",
    ]  # fmt: skip


def folder(root) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted((root / "out").iterdir())}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=str)
def test_killed_while_tracking_leaves_the_folder_as_it_was(kitti, sig):
    marks = kitti / "marks"
    proc = start("kitti", marks, track_args(kitti))
    wait_for(lambda: marks_of(marks, "worker"), proc, "tracking")
    proc.send_signal(sig)
    assert finish(proc)[0] == (143 if sig == signal.SIGTERM else -signal.SIGKILL)
    assert folder(kitti) == OLD and temporaries(kitti / "out") == []


def test_killed_while_renaming_is_marked_until_a_run_completes(kitti, capsys):
    marks = kitti / "marks"
    # rename 1 puts the marker in place, rename 2 the new 0000.txt: killed before config.yaml
    proc = start("commit:2", marks, track_args(kitti))
    wait_for(lambda: marks_of(marks, "commit"), proc, "the second rename")
    proc.send_signal(signal.SIGKILL)
    assert finish(proc)[0] == -signal.SIGKILL
    left = folder(kitti)
    assert INCOMPLETE_MARKER in left and left["0000.txt"] != OLD["0000.txt"]
    assert main(eval_args(kitti)) == 2
    assert "was killed while writing this folder" in capsys.readouterr().err
    assert main(track_args(kitti)) == 0  # a complete run clears the mark and the litter
    done = folder(kitti)
    assert INCOMPLETE_MARKER not in done and temporaries(kitti / "out") == []
    assert done["notes.md"] == OLD["notes.md"] and "association" in done["config.yaml"]
    assert main(eval_args(kitti)) == 0


def test_sigterm_while_renaming_completes_the_set(kitti):
    marks = kitti / "marks"
    proc = start("commit:2", marks, track_args(kitti))
    wait_for(lambda: marks_of(marks, "commit"), proc, "the second rename")
    proc.send_signal(signal.SIGTERM)
    (marks / "release").write_text("")
    assert finish(proc)[0] == 143
    done = folder(kitti)
    assert INCOMPLETE_MARKER not in done and "association" in done["config.yaml"]
    assert done["0000.txt"] != OLD["0000.txt"] and temporaries(kitti / "out") == []
