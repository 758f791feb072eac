"""Killing `easypoly track` (SIGINT, SIGTERM, SIGKILL) while it tracks or while it renames its
outputs: the pool workers die with it, and what is left is the old outputs or the new ones,
never a mix, and no temporaries (after a SIGKILL the next run removes them)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
import yaml
from faults import (
    alive,
    as_a_terminal_starts_it,
    finish,
    marks_of,
    start,
    temporaries,
    wait_for,
)

from easypoly.cli import main
from easypoly.pipeline.executors import usable_cores
from easypoly.sim import simulate_world

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG and /proc are Linux's"
)

OLD_TRACKS, OLD_CONFIG = b'{"old": "tracks"}', b"old: config\n"
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -signal.SIGKILL}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return simulate_world(tmp_path_factory.mktemp("world"), scenes=4, samples=10, seed=3)


@pytest.fixture
def out(tmp_path):
    """A previous run's outputs in their own folder."""
    folder = tmp_path / "runs"
    folder.mkdir()
    (folder / "tracks.json").write_bytes(OLD_TRACKS)
    (folder / "tracks.config.yaml").write_bytes(OLD_CONFIG)
    return folder / "tracks.json"


def track_args(world, out, *extra) -> list[str]:
    return [
        "track", "--dataroot", str(world.dataroot), "--version", world.version,
        "--split", world.split, "--detections", str(world.detections_path),
        "--out", str(out), *extra,
    ]  # fmt: skip


def old_outputs_kept(out) -> bool:
    config = out.with_suffix(".config.yaml")
    return out.read_bytes() == OLD_TRACKS and config.read_bytes() == OLD_CONFIG


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=str)
def test_killed_while_tracking_the_workers_die_and_old_outputs_stay(world, out, tmp_path, sig):
    if usable_cores() < 2:
        pytest.skip("a process pool needs 2 usable cores")
    marks = tmp_path / "marks"
    proc = start("scene", marks, track_args(world, out, "--workers", "2", "--engine", "process"))
    wait_for(lambda: len(marks_of(marks, "worker")) == 2, proc, "two workers tracking")
    workers = marks_of(marks, "worker")
    assert set(workers.values()) == {proc.pid}  # the pool's workers, children of the run
    proc.send_signal(sig)
    rc, err = finish(proc)
    assert rc == EXIT[sig], err
    if sig == signal.SIGTERM:
        assert "terminated by SIGTERM" in err and "Traceback" not in err
    wait_for(lambda: not any(alive(pid) for pid in workers), what="the workers to exit")
    assert old_outputs_kept(out)
    assert temporaries(out.parent) == []


def test_a_killed_worker_is_a_clear_error_and_stops_the_others(world, out, tmp_path):
    if usable_cores() < 2:
        pytest.skip("a process pool needs 2 usable cores")
    marks = tmp_path / "marks"
    proc = start("scene", marks, track_args(world, out, "--workers", "2", "--engine", "process"))
    wait_for(lambda: len(marks_of(marks, "worker")) == 2, proc, "two workers tracking")
    workers = list(marks_of(marks, "worker"))
    os.kill(workers[0], signal.SIGKILL)  # as the out-of-memory killer would
    rc, err = finish(proc)
    assert rc == 2 and "a worker process died while tracking" in err, err
    wait_for(lambda: not any(alive(pid) for pid in workers), what="the other worker to exit")
    assert old_outputs_kept(out) and temporaries(out.parent) == []


def test_under_nohup_sighup_stops_neither_the_run_nor_its_workers(world, out, tmp_path):
    if usable_cores() < 2:
        pytest.skip("a process pool needs 2 usable cores")
    marks = tmp_path / "marks"
    argv = track_args(world, out, "--workers", "2", "--engine", "process")
    proc = start("scene", marks, argv, nohup=True)
    wait_for(lambda: len(marks_of(marks, "worker")) == 2, proc, "two workers tracking")
    workers = list(marks_of(marks, "worker"))
    for pid in [proc.pid, *workers]:  # the terminal hangs up on the whole group
        os.kill(pid, signal.SIGHUP)
    with pytest.raises(subprocess.TimeoutExpired):
        proc.wait(timeout=1.0)
    assert all(alive(pid) for pid in workers)
    proc.send_signal(signal.SIGTERM)
    assert finish(proc)[0] == 143
    wait_for(lambda: not any(alive(pid) for pid in workers), what="the workers to exit")
    assert old_outputs_kept(out)


def test_sigterm_of_a_serial_run_cleans_up(world, out, tmp_path):
    marks = tmp_path / "marks"
    proc = start("scene", marks, track_args(world, out, "--workers", "1"))
    wait_for(lambda: marks_of(marks, "worker"), proc, "tracking")
    proc.send_signal(signal.SIGTERM)
    rc, err = finish(proc)
    assert rc == 143, err
    assert old_outputs_kept(out) and temporaries(out.parent) == []


def test_sigterm_while_writing_removes_the_temporaries(world, out, tmp_path):
    marks = tmp_path / "marks"
    proc = start("staged", marks, track_args(world, out, "--workers", "1"))
    wait_for(lambda: marks_of(marks, "staged"), proc, "the first temporary")
    assert temporaries(out.parent)  # the new tracks, not yet renamed
    proc.send_signal(signal.SIGTERM)
    assert finish(proc)[0] == 143
    assert old_outputs_kept(out) and temporaries(out.parent) == []


def test_sigkill_between_the_renames_never_mixes_runs(world, out, tmp_path):
    marks = tmp_path / "marks"
    proc = start("commit:1", marks, track_args(world, out, "--workers", "1"))
    wait_for(lambda: marks_of(marks, "commit"), proc, "the first rename")
    proc.send_signal(signal.SIGKILL)
    assert finish(proc)[0] == -signal.SIGKILL
    config = out.with_suffix(".config.yaml")
    # the new tracks are in place and the old config is gone: never new tracks beside it
    assert out.read_bytes().startswith(b'{"meta"') and not config.exists()
    assert temporaries(out.parent)  # the new config's temporary, left by the killed run
    assert main(track_args(world, out, "--workers", "1", "--quiet")) == 0
    assert temporaries(out.parent) == []  # the next run removes the dead run's temporaries
    assert yaml.safe_load(config.read_text())["association"]


def test_sigterm_between_the_renames_waits_for_the_set(world, out, tmp_path):
    marks = tmp_path / "marks"
    proc = start("commit:1", marks, track_args(world, out, "--workers", "1"))
    wait_for(lambda: marks_of(marks, "commit"), proc, "the first rename")
    proc.send_signal(signal.SIGTERM)
    (marks / "release").write_text("")
    rc, err = finish(proc)
    assert rc == 143, err  # stopped, but only once the set was complete
    config = yaml.safe_load(out.with_suffix(".config.yaml").read_text())
    assert out.read_bytes().startswith(b'{"meta"') and config["association"]
    assert temporaries(out.parent) == []


#: run_scenes on a process pool whose workers hold; once both hold, SIGINT is sent to a helper
#: thread of the parent rather than to its main thread (the kernel may pick any thread)
SIGNAL_TO_ANOTHER_THREAD = """
import signal, sys, threading, time
from pathlib import Path
import easypoly.pipeline.chunks as chunks
import easypoly.pipeline.executors as executors
from easypoly.commands.track import scene_inputs
from easypoly.config import load_config
from easypoly.datasets.nuscenes import load_split, read_detections

dataroot, version, split_name, detections, marks, with_progress = sys.argv[1:]
marks = Path(marks)

def held(*args, **kwargs):
    (marks / str(threading.get_native_id())).write_text("")
    while True:
        time.sleep(0.1)

def interrupt_this_thread():
    while len(list(marks.iterdir())) < 2:
        time.sleep(0.05)
    signal.pthread_kill(threading.get_ident(), signal.SIGINT)

chunks.run_scene = held
split = load_split(dataroot, version, split_name)
scenes = scene_inputs(split, read_detections(detections, split))
threading.Thread(target=interrupt_this_thread, daemon=True).start()
progress = (lambda n: None) if with_progress == "1" else None
try:
    executors.run_scenes(load_config("fastpoly"), scenes, engine="process", workers=2,
                         progress=progress)
except KeyboardInterrupt:
    print("interrupted")
"""


@pytest.mark.parametrize("with_progress", ["0", "1"])
def test_a_signal_delivered_to_another_thread_still_stops_the_pool(world, tmp_path, with_progress):
    """The main thread waits for the workers with a timeout, so that a Ctrl-C the kernel hands
    to one of the pool's threads is acted on (a wait without one blocked for ever)."""
    if usable_cores() < 2:
        pytest.skip("a process pool needs 2 usable cores")
    marks = tmp_path / "marks"
    marks.mkdir()
    argv = [str(world.dataroot), world.version, world.split, str(world.detections_path),
            str(marks), with_progress]  # fmt: skip
    done = subprocess.run([sys.executable, "-c", SIGNAL_TO_ANOTHER_THREAD, *argv],
                          capture_output=True, text=True, timeout=120,
                          preexec_fn=as_a_terminal_starts_it)  # fmt: skip
    assert done.returncode == 0 and done.stdout.strip() == "interrupted", done.stderr
    workers = [int(p.name) for p in marks.iterdir()]
    wait_for(lambda: not any(alive(pid) for pid in workers), what="the workers to exit")
