"""Fault tests' tools: run the ``easypoly`` command in a subprocess that stops at a chosen
point, so that a test can signal it there; poll for what it announces.

    python tests/faults.py HOLD MARKS easypoly-arguments...

HOLD is where the run waits: ``scene`` (every scene, in each pool worker or in the serial
loop), ``kitti`` (every KITTI sequence), ``staged`` (after the first temporary of an
:class:`easypoly.io_utils.OutputSet` is written) or ``commit:N`` (after the N-th rename inside
:meth:`easypoly.io_utils.OutputSet.commit`, until ``MARKS/release`` exists). Each process that
reaches the point writes ``MARKS/<kind>-<pid>`` (its parent's pid inside).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

DEADLINE_S = 120.0  # generous: the machine running the tests may be loaded


def _announce(marks: Path, kind: str) -> None:
    (marks / f"{kind}-{os.getpid()}").write_text(str(os.getppid()))


def _hold_forever(marks: Path, kind: str):
    def held(*args, **kwargs):
        _announce(marks, kind)
        while True:
            time.sleep(0.1)

    return held


def _install(hold: str, marks: Path) -> None:
    if hold == "scene":
        import easypoly.pipeline.chunks as chunks

        chunks.run_scene = _hold_forever(marks, "worker")
    elif hold == "kitti":
        import easypoly.datasets.kitti.run as run

        run.track_sequence = _hold_forever(marks, "worker")
    elif hold == "staged":
        import easypoly.io_utils as io_utils

        write_bytes, hold_forever = io_utils.OutputSet.write_bytes, _hold_forever(marks, "staged")

        def held_write(self, target, data, *args, **kwargs):
            tmp = write_bytes(self, target, data, *args, **kwargs)
            hold_forever()
            return tmp

        io_utils.OutputSet.write_bytes = held_write
    elif hold.startswith("commit:"):
        import easypoly.io_utils as io_utils

        at = int(hold.partition(":")[2])
        state = {"on": False, "renames": 0}
        commit, replace = io_utils.OutputSet.commit, os.replace

        def counting_commit(self):
            state["on"] = True
            try:
                return commit(self)
            finally:
                state["on"] = False

        def held_replace(src, dst, *args, **kwargs):
            replace(src, dst, *args, **kwargs)
            if state["on"]:
                state["renames"] += 1
                if state["renames"] == at:
                    _announce(marks, "commit")
                    while not (marks / "release").exists():
                        time.sleep(0.05)

        io_utils.OutputSet.commit = counting_commit
        os.replace = held_replace
    else:
        raise SystemExit(f"unknown hold {hold!r}")


def as_a_terminal_starts_it() -> None:
    """``preexec_fn``: the signals a shell's foreground command takes as they come. A test run
    started in the background by a non-interactive shell (``.ci/run &``) ignores SIGINT and
    SIGQUIT (POSIX), ``nohup`` SIGHUP, and a child inherits that: a run to be stopped by them
    must not."""
    for sig in (signal.SIGINT, signal.SIGQUIT, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def _as_nohup_starts_it() -> None:
    as_a_terminal_starts_it()
    signal.signal(signal.SIGHUP, signal.SIG_IGN)


def start(hold: str, marks: Path, argv: list[str], nohup: bool = False) -> subprocess.Popen:
    """Start ``easypoly argv`` stopping at ``hold`` (see the module); ``nohup``: with SIGHUP
    ignored, as ``nohup`` starts it."""
    marks.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen(
        [sys.executable, __file__, hold, str(marks), *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_as_nohup_starts_it if nohup else as_a_terminal_starts_it,
    )


def marks_of(marks: Path, kind: str) -> dict[int, int]:
    """{pid: parent pid} of the processes that announced ``kind``."""
    out = {}
    for path in marks.glob(f"{kind}-*"):
        text = path.read_text()
        if text:
            out[int(path.name.rpartition("-")[2])] = int(text)
    return out


def wait_for(predicate, proc: subprocess.Popen | None = None, what: str = "") -> None:
    """Poll ``predicate`` until true; fail if ``proc`` ends first or the deadline passes."""
    deadline = time.monotonic() + DEADLINE_S
    while not predicate():
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"exited {proc.returncode} before {what}:\n{out}\n{err}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as handle:
            return handle.read().rpartition(")")[2].split()[0] != "Z"
    except FileNotFoundError:
        return False


def finish(proc: subprocess.Popen) -> tuple[int, str]:
    """Wait for ``proc``; (return code, stderr)."""
    _, err = proc.communicate(timeout=DEADLINE_S)
    return proc.returncode, err


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.name.endswith(".tmp"))


if __name__ == "__main__":
    _install(sys.argv[1], Path(sys.argv[2]))
    from easypoly.cli import main

    sys.exit(main(sys.argv[3:]))
