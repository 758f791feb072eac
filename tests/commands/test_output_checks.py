"""Every command that writes checks its outputs before the work starts; `track` respects the
umask, writes through symlinks, refuses special files; `--workers` is capped and defaults to
what is never slower than serial; a wrong Ray address fails fast."""

from __future__ import annotations

import os
import re
import socket
import stat
import subprocess
import sys
import textwrap

import pytest

from easypoly.cli import main
from easypoly.pipeline import executors
from easypoly.sim import simulate_world


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return simulate_world(tmp_path_factory.mktemp("world"), scenes=3, samples=10, seed=2)


def track_args(world, out, *extra) -> list[str]:
    return [
        "track", "--dataroot", str(world.dataroot), "--version", world.version,
        "--split", world.split, "--detections", str(world.detections_path),
        "--out", str(out), "--quiet", *extra,
    ]  # fmt: skip


def no_work(monkeypatch, target: str) -> None:
    """Make ``target`` (module.attribute) fail the test if the command reaches it."""

    def fail(*args, **kwargs):
        raise AssertionError(f"{target} ran before the output check")

    monkeypatch.setattr(target, fail)


def test_track_checks_out_and_detections_before_reading(world, tmp_path, monkeypatch, capsys):
    no_work(monkeypatch, "easypoly.datasets.nuscenes.read_detections")
    (tmp_path / "file").write_text("x")
    (tmp_path / "out.config.yaml").mkdir()
    cases = [
        (track_args(world, tmp_path), "--out .* is a directory"),
        (track_args(world, tmp_path / "file" / "t.json"), "is not a directory"),
        (track_args(world, tmp_path / "out.json"), r"--out \(its config file\) .* is a directory"),
    ]
    bad_detections = track_args(world, tmp_path / "t.json")
    bad_detections[bad_detections.index("--detections") + 1] = str(tmp_path)
    cases.append((bad_detections, "--detections .* is a directory; give the file"))
    if sys.platform.startswith("linux"):
        cases.append((track_args(world, "/proc/easypoly/t.json"), "cannot write in /proc"))
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "easypoly track: error:" in err and "Traceback" not in err
        assert re.search(message, err), (message, err)


@pytest.mark.skipif(os.name != "posix", reason="POSIX special files and modes")
def test_track_refuses_a_device_writes_through_a_symlink_and_respects_the_umask(world, tmp_path):
    node = tmp_path / "null"
    if os.geteuid() == 0:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    else:
        os.mkfifo(node)
    assert main(track_args(world, node, "--workers", "1")) == 2
    assert not stat.S_ISREG(node.lstat().st_mode)
    real = tmp_path / "runs" / "real.json"
    real.parent.mkdir()
    real.write_text("old")
    real.chmod(0o600)
    link = tmp_path / "latest.json"
    link.symlink_to(real)
    old = os.umask(0o027)
    try:
        assert main(track_args(world, link, "--workers", "1")) == 0
    finally:
        os.umask(old)
    assert link.is_symlink() and real.read_text().startswith('{"meta"')
    assert stat.S_IMODE(real.stat().st_mode) == 0o600  # replaced: keeps its mode
    config = tmp_path / "latest.config.yaml"  # beside the name given
    assert stat.S_IMODE(config.stat().st_mode) == 0o640  # new: 0666 less the umask 027


def test_every_writing_command_checks_before_the_work(world, tmp_path, monkeypatch, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    a_dir = tmp_path / "dir"
    a_dir.mkdir()
    no_work(monkeypatch, "easypoly.commands.evaluate.compute_metrics")
    no_work(monkeypatch, "easypoly.sim.simulate_world")
    no_work(monkeypatch, "easypoly.datasets.kitti.run.load_split_inputs")
    no_work(monkeypatch, "easypoly.eval.kitti.hota.load_pairs")
    no_work(monkeypatch, "easypoly.datasets.kitti.nuscenes_export.export_benchmark")
    ev = ["eval", "--dataroot", str(world.dataroot), "--version", world.version, "--split",
          world.split, "--results", str(world.detections_path)]  # fmt: skip
    kitti_track = ["kitti", "track", "--detections", str(a_dir), "--seqmap", str(a_file),
                   "--calib", str(a_dir)]  # fmt: skip
    kitti_eval = ["kitti", "eval", "--labels", str(a_dir), "--results", str(a_dir),
                  "--seqmap", str(a_file)]  # fmt: skip
    to_nus = ["kitti", "to-nuscenes", "--labels", str(a_dir), "--seqmap", str(a_file)]
    cases = [
        (ev + ["--out-metrics", str(a_dir)], "--out-metrics .* is a directory"),
        (ev[:-1] + [str(a_dir)], "--results .* is a directory"),
        (["simulate", "--out", str(a_file)], "--out .* exists and is not a directory"),
        (["demo", "--keep", str(a_file)], "--keep .* exists and is not a directory"),
        (kitti_track + ["--out", str(a_file)], "--out .* exists and is not a directory"),
        (kitti_eval + ["--out-metrics", str(a_dir)], "--out-metrics .* is a directory"),
        (to_nus + ["--out", str(a_file / "x")], "is not a directory"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "error:" in err and "Traceback" not in err
        assert re.search(message, err), (message, err)


def test_default_workers_never_exceed_serial_on_two_cores_and_caps(monkeypatch):
    monkeypatch.setattr(executors, "usable_cores", lambda: 2)
    assert executors.default_workers(150, 6000) == 1
    assert executors.plan_workers(None, 150, "process", 6000) == (1, None)
    workers, note = executors.plan_workers(1000, 3, "process")
    assert workers == 2 and "capped at 2: 3 scenes, 2 usable cores" in note
    monkeypatch.setattr(executors, "usable_cores", lambda: 16)
    assert executors.default_workers(150, 6000) == 15  # one core left to the parent
    assert executors.default_workers(5, 6000) == 5  # at most one per scene
    assert executors.default_workers(10, 400) == 1  # small worlds: serial
    assert executors.plan_workers(1000, 3, "process")[0] == 3
    assert executors.plan_workers(1000, 3, "ray") == (3, "--workers 1000 capped at 3: 3 scenes")
    assert executors.plan_workers(8, 3, "serial") == (1, None)


def test_track_caps_workers_with_a_note(world, tmp_path, monkeypatch, capsys):
    used = []
    real = executors._run_process_pool

    def spy(config, scenes, workers, *rest):
        used.append(workers)
        return real(config, scenes, workers, *rest)

    monkeypatch.setattr(executors, "_run_process_pool", spy)
    out = tmp_path / "t.json"
    argv = track_args(world, out, "--workers", "1000")
    argv.remove("--quiet")
    assert main(argv) == 0
    cap = min(3, executors.usable_cores())
    assert f"note: --workers 1000 capped at {cap}: 3 scenes" in capsys.readouterr().err
    assert used == ([cap] if cap > 1 else [])
    serial = tmp_path / "s.json"
    assert main(track_args(world, serial, "--workers", "1")) == 0
    assert out.read_bytes() == serial.read_bytes()


def unused_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_ray_address_nobody_listens_on_fails_at_once(world, tmp_path, monkeypatch, capsys):
    no_work(monkeypatch, "easypoly.datasets.nuscenes.read_detections")
    argv = track_args(world, tmp_path / "t.json", "--engine", "ray", "--address",
                      f"127.0.0.1:{unused_port()}", "--ray-timeout", "5")  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "cannot reach a Ray cluster there" in err and "Traceback" not in err


def test_ray_address_that_does_not_answer_times_out(tmp_path):
    """A port that accepts connections and never speaks: an error naming the address, not a
    hang. Ray up to 2.60 waits (our timeout's message); 2.61 fails within the timeout on its
    token check (AuthenticationError, which we pass on)."""
    pytest.importorskip("ray", reason="the optional 'ray' extra is not installed")
    script = textwrap.dedent(
        """
        import socket, sys
        from scenes import make_scene
        from easypoly.config import load_config
        from easypoly.errors import EasyPolyError
        from easypoly.pipeline import run_scenes

        server = socket.socket()  # accepts connections, never speaks
        server.bind(("127.0.0.1", 0))
        server.listen(64)
        address = "127.0.0.1:%d" % server.getsockname()[1]
        try:
            run_scenes(load_config("easypoly"), [make_scene("s", 0, frames=3)], engine="ray",
                       address=address, connect_timeout=2)
        except EasyPolyError as error:
            print("ERROR", error)
            sys.exit(0)
        sys.exit(1)
        """
    )
    tests = os.path.dirname(os.path.dirname(__file__))
    env = {**os.environ, "PYTHONPATH": tests + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=240, env=env
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.startswith("ERROR --address 127.0.0.1:"), done.stdout
    assert (
        "no answer from a Ray cluster within 2 s" in done.stdout
        or "AuthenticationError" in done.stdout
    ), done.stdout
