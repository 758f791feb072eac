"""Safe output (easypoly.io_utils): checks before the work, modes, symlinks, special files,
temporaries, sets of files committed together; held-back signals (easypoly.interrupts)."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys

import pytest

from easypoly import io_utils
from easypoly.errors import InputError
from easypoly.interrupts import Terminated, deferred_signals, terminate_on_signals
from easypoly.io_utils import (
    OutputError,
    OutputSet,
    atomic_write_bytes,
    check_input_file,
    check_output_dir,
    check_output_file,
    current_umask,
    sweep_stale_temporaries,
)

posix_only = pytest.mark.skipif(os.name != "posix", reason="POSIX file modes and signals")
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux /proc")


def litter(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture
def umask():
    """Set the umask for one test; restore it afterwards."""
    old = os.umask(0o022)
    yield lambda mask: os.umask(mask)
    os.umask(old)


@posix_only
@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_files_get_the_umask_mode_and_replaced_files_keep_theirs(tmp_path, umask, mask, mode):
    umask(mask)
    assert current_umask() == mask
    assert current_umask() == mask  # reading it does not change it
    path = atomic_write_bytes(tmp_path / "new.json", b"{}")
    assert stat.S_IMODE(path.stat().st_mode) == mode
    kept = tmp_path / "kept.json"
    kept.write_bytes(b"old")
    kept.chmod(0o640)
    atomic_write_bytes(kept, b"new")
    assert stat.S_IMODE(kept.stat().st_mode) == 0o640 and kept.read_bytes() == b"new"
    with OutputSet() as outputs:
        outputs.write_bytes(tmp_path / "a.json", b"a")
        write = outputs.stage(tmp_path / "b.txt")
        write.write_text("b")
        outputs.commit()
    assert {stat.S_IMODE((tmp_path / n).stat().st_mode) for n in ("a.json", "b.txt")} == {mode}


@posix_only
def test_symlinks_are_written_through(tmp_path):
    real = tmp_path / "runs" / "real.json"
    real.parent.mkdir()
    real.write_bytes(b"old")
    link = tmp_path / "latest.json"
    link.symlink_to(real)
    atomic_write_bytes(link, b"new")
    assert link.is_symlink() and real.read_bytes() == b"new"
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "runs" / "missing.json")
    atomic_write_bytes(dangling, b"x")
    assert dangling.is_symlink() and (tmp_path / "runs" / "missing.json").read_bytes() == b"x"
    assert litter(tmp_path) == [] and litter(real.parent) == []


def special_file(tmp_path):
    """A character device (root: a copy of /dev/null's node) or a FIFO, inside tmp_path."""
    path = tmp_path / "null"
    if os.geteuid() == 0:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    else:
        os.mkfifo(path)
    return path


@posix_only
def test_special_files_and_directories_are_refused_never_replaced(tmp_path):
    node = special_file(tmp_path)
    before = node.lstat()
    link = tmp_path / "link"
    link.symlink_to(node)
    for target in (node, link):
        with pytest.raises(OutputError, match="is a (device|FIFO)"):
            atomic_write_bytes(target, b"x")
        with pytest.raises(OutputError, match="--out .* is a (device|FIFO)"):
            check_output_file(target)
        with pytest.raises(OutputError):
            OutputSet().stage(target)
    with pytest.raises(OutputError, match="symlink points to"):
        check_output_file(link)
    after = node.lstat()
    assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode)
    assert after.st_ino == before.st_ino and link.is_symlink()
    with pytest.raises(OutputError, match="is a directory"):
        atomic_write_bytes(tmp_path, b"x")
    assert litter(tmp_path) == []


def test_real_dev_null_is_refused_by_the_check():
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    with pytest.raises(OutputError, match="--out /dev/null is a device"):
        check_output_file("/dev/null")


def test_checks_before_the_work(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="--out .* is a directory"):
        check_output_file(tmp_path)
    with pytest.raises(OutputError, match="is not a directory"):
        check_output_file(tmp_path / "file" / "out.json")
    with pytest.raises(OutputError, match="exists and is not a directory"):
        check_output_dir(tmp_path / "file")
    # folders that do not exist yet are fine (created when written), and nothing is left
    assert check_output_file(tmp_path / "a" / "b" / "out.json").name == "out.json"
    check_output_dir(tmp_path / "new" / "dir")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    with pytest.raises(InputError, match="--detections .* is a directory"):
        check_input_file(tmp_path, "--detections")
    with pytest.raises(InputError, match="no such file"):
        check_input_file(tmp_path / "missing.json", "--detections")


@linux_only
def test_an_unwritable_place_is_reported(tmp_path):
    with pytest.raises(OutputError, match="cannot write in /proc"):
        check_output_file("/proc/easypoly-test/out.json")
    if os.geteuid() != 0:  # root writes through permission bits
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        try:
            with pytest.raises(OutputError, match="cannot write in"):
                check_output_file(locked / "out.json", "--out-metrics")
        finally:
            locked.chmod(0o700)


def dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_temporaries_of_killed_processes_are_swept(tmp_path):
    host = io_utils._HOST
    dead = tmp_path / f".out.json.{host}-{dead_pid()}.k2j4x_8.tmp"
    alive = tmp_path / f".out.json.{host}-{os.getppid()}.a1b2c3.tmp"
    other_host = tmp_path / f".out.json.{host}x-{dead_pid()}.a1b2c3.tmp"
    user_file = tmp_path / "notes.tmp"
    for path in (dead, alive, other_host, user_file):
        path.write_text("x")
    atomic_write_bytes(tmp_path / "out.json", b"{}")
    assert not dead.exists()
    assert alive.exists() and other_host.exists() and user_file.exists()
    assert sweep_stale_temporaries(tmp_path) == []


def test_output_set_is_all_or_nothing(tmp_path):
    main, config = tmp_path / "tracks.json", tmp_path / "tracks.config.yaml"
    main.write_bytes(b"old tracks")
    config.write_bytes(b"old config")
    with pytest.raises(RuntimeError), OutputSet() as outputs:
        outputs.write_bytes(main, b"new tracks")
        outputs.write_bytes(config, b"new config")
        raise RuntimeError("interrupted before the commit")
    assert main.read_bytes() == b"old tracks" and config.read_bytes() == b"old config"
    assert litter(tmp_path) == []
    with OutputSet(marker=tmp_path / "INCOMPLETE", marker_text="x") as outputs:
        outputs.write_bytes(main, b"new tracks")
        outputs.write_bytes(config, b"new config")
        assert outputs.commit() == [main.resolve(), config.resolve()]
    assert main.read_bytes() == b"new tracks" and config.read_bytes() == b"new config"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tracks.config.yaml", "tracks.json"]


@pytest.fixture
def ctrl_c_raises():
    """SIGINT raises KeyboardInterrupt here, as in a terminal's foreground command, even when
    the test run itself was started with it ignored (in the background by a script)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@posix_only
def test_signals_wait_for_the_end_of_a_deferred_section(ctrl_c_raises):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with pytest.raises(Terminated) as info, terminate_on_signals():
        with deferred_signals():
            os.kill(os.getpid(), signal.SIGTERM)
            with deferred_signals():  # nests
                pass
            reached = True  # the signal did not cut the section
        pytest.fail("Terminated expected when the section ends")
    assert reached and info.value.signum == signal.SIGTERM
    with pytest.raises(KeyboardInterrupt):
        with deferred_signals():
            os.kill(os.getpid(), signal.SIGINT)
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
