"""Safe file output: checked before the work starts, written atomically, sets committed together.

* :func:`check_output_file` / :func:`check_output_dir` / :func:`check_input_file`: the commands'
  checks before any work (an ``--out`` that is a directory, a device, or in a place that cannot
  be written stops at once with a message naming the option).
* :func:`atomic_write_bytes` (and ``_text`` / ``_json``): write a temporary file beside the
  target, fsync, rename over the target: readers see the old file or the new one, never half of
  one. Symlinks are written through (the link stays, the file it points to is replaced); a
  target that is not a regular file (device, FIFO, socket, directory) is refused, never
  replaced. New files get the mode ``open()`` would give them (0666 less the umask), replaced
  files keep theirs.
* :class:`OutputSet`: several files (a submission and its config, a KITTI results folder)
  written as temporaries first and renamed together with SIGINT / SIGTERM held back, so that
  a run's outputs are never a mix of two runs.
* Temporaries are named ``.<name>.<host>-<pid>.<random>.tmp``; they are removed on any error,
  Ctrl-C or SIGTERM, and the ones a killed process (SIGKILL) left are removed by the next write
  into the same folder (only those of processes of this host that no longer exist).
"""

from __future__ import annotations

import errno
import os
import re
import socket
import stat
import tempfile
import threading
from pathlib import Path

import orjson

from easypoly.errors import EasyPolyError, InputError
from easypoly.interrupts import deferred_signals


class OutputError(EasyPolyError, OSError):
    """An output path cannot be written (or must not be replaced); the message names it."""


# ----------------------------------------------------------------------------- modes


_umask_lock = threading.Lock()


def current_umask() -> int:
    """The process umask, read without changing it where the system allows (Linux
    ``/proc/self/status``); elsewhere set and restored at once under a lock (to 0o077
    meanwhile, so that a file another thread creates in that instant is only more private)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _umask_lock:
        mask = os.umask(0o077)
        os.umask(mask)
    return mask


def _mode_for(target: Path) -> int:
    """Permission bits for a file written at ``target``: the existing file's, else 0666 less
    the umask (what ``open(target, "w")`` gives)."""
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        return 0o666 & ~current_umask()


# ----------------------------------------------------------------------------- temporaries

_HOST = re.sub(r"[^A-Za-z0-9]", "", socket.gethostname())[:12] or "host"
_TMP_RE = re.compile(r"^\..+\.(?P<host>[A-Za-z0-9]{1,12})-(?P<pid>\d+)\.[a-z0-9_]+\.tmp$")


def _tmp_prefix(target: Path) -> str:
    return f".{target.name}.{_HOST}-{os.getpid()}."


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie has finished: its temporaries are litter
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as handle:
            return handle.read().rpartition(")")[2].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def sweep_stale_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporaries that killed easypoly processes of this host left in ``folder``;
    return what was removed."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        match = _TMP_RE.match(entry.name)
        if match is None or match["host"] != _HOST or _pid_alive(int(match["pid"])):
            continue
        try:
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def _new_temporary(target: Path) -> tuple[int, Path]:
    """(fd, path) of a new temporary file beside ``target``, with the mode the target will get."""
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(target), suffix=".tmp", dir=target.parent)
    try:
        os.fchmod(fd, _mode_for(target))
    except OSError:
        pass
    return fd, Path(tmp)


def _fsync(path: Path, directory: bool = False) -> None:
    """fsync a file (or, ``directory``, a folder's entries); where that fails, nothing."""
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ----------------------------------------------------------------------------- targets


def resolve_output(path: str | os.PathLike[str], option: str | None = None) -> Path:
    """The file a write to ``path`` replaces: ``path`` with symlinks followed. Raises
    :class:`OutputError` when that exists and is not a regular file (directory, device, FIFO,
    socket: a rename would replace it, e.g. destroy ``/dev/null``)."""
    given = Path(path)
    target = Path(os.path.realpath(given))
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except NotADirectoryError:
        blocking = _nearest_existing(target.parent)
        raise OutputError(f"{_name(given, option)}: {blocking} is not a directory") from None
    except OSError as error:
        raise OutputError(f"{_name(given, option)}: cannot inspect it ({error.strerror})") from None
    if stat.S_ISREG(mode):
        return target
    kind = "a directory" if stat.S_ISDIR(mode) else _special_kind(mode)
    via = f" (the symlink points to {target})" if given.is_symlink() else ""
    hint = "give a file path" if stat.S_ISDIR(mode) else "easypoly only replaces regular files"
    raise OutputError(f"{_name(given, option)} is {kind}{via}; {hint}")


def _special_kind(mode: int) -> str:
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _name(path: Path, option: str | None) -> str:
    return f"{option} {path}" if option else str(path)


def _nearest_existing(folder: Path) -> Path:
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


def _check_writable_folder(folder: Path, given: Path, option: str | None) -> None:
    """``folder`` (created later if absent) can receive new files: probe with a temporary."""
    existing = _nearest_existing(folder.absolute())
    if not existing.is_dir():
        raise OutputError(f"{_name(given, option)}: {existing} is not a directory")
    try:
        fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(given), suffix=".tmp", dir=existing)
    except OSError as error:
        raise OutputError(
            f"{_name(given, option)}: cannot write in {existing} ({error.strerror})"
        ) from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path: str | os.PathLike[str], option: str | None = "--out") -> Path:
    """Check, before any work, that ``path`` can be written as a file (see
    :func:`resolve_output`; its folder exists or can be created, and takes new files).
    Returns the resolved target; raises :class:`OutputError` naming ``option``."""
    given = Path(path)
    if str(path).endswith(os.sep) or given.is_dir():
        raise OutputError(f"{_name(given, option)} is a directory; give a file path")
    target = resolve_output(given, option)
    _check_writable_folder(target.parent, given, option)
    return target


def check_output_dir(path: str | os.PathLike[str], option: str | None = "--out") -> Path:
    """Check, before any work, that ``path`` is (or can be created as) a folder that takes new
    files. Returns it; raises :class:`OutputError` naming ``option``."""
    given = Path(path)
    if given.exists() and not given.is_dir():
        raise OutputError(f"{_name(given, option)} exists and is not a directory")
    _check_writable_folder(given, given, option)
    return given


def check_input_file(path: str | os.PathLike[str], option: str, must_exist: bool = True) -> Path:
    """Check that ``path`` is an existing (``must_exist``), readable file, not a directory;
    raises :class:`~easypoly.errors.InputError` naming ``option``."""
    given = Path(path)
    if given.is_dir():
        raise InputError(f"{option} {given} is a directory; give the file")
    if not must_exist and not given.exists():
        return given
    if not given.exists():
        raise InputError(f"{option} {given}: no such file")
    if not os.access(given, os.R_OK):
        raise InputError(f"{option} {given}: not readable")
    return given


# ----------------------------------------------------------------------------- single files


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (never leaves a half-written file); return the path.

    Symlinks are written through; a target that exists and is not a regular file is refused
    (:class:`OutputError`); new files get 0666 less the umask, replaced ones keep their mode.
    """
    path = Path(path)
    target = resolve_output(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    sweep_stale_temporaries(target.parent)
    tmp = None
    try:
        with deferred_signals():  # no temporary without its name recorded for the cleanup
            fd, tmp = _new_temporary(target)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
        tmp = None
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    _fsync(target.parent, directory=True)
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], obj: object, indent: bool = False) -> Path:
    """Serialise ``obj`` with orjson (numpy arrays allowed) and write it atomically."""
    option = orjson.OPT_SERIALIZE_NUMPY | (orjson.OPT_INDENT_2 if indent else 0)
    return atomic_write_bytes(path, orjson.dumps(obj, option=option))


# ----------------------------------------------------------------------------- sets of files


class OutputSet:
    """Files that become visible together: the outputs of one run.

    ``stage(target)`` / ``write_bytes(target, data)`` write each file as a temporary beside its
    target; ``commit()`` then, with SIGINT / SIGTERM / SIGHUP held back, (1) writes ``marker``
    when given, (2) removes the targets after the first that exist (files describing the first,
    e.g. its config: never left beside a new first file), (3) renames every temporary over its
    target in order, (4) removes the marker. A crash (SIGKILL, power loss) inside commit leaves
    the old first file without its companions, or -- with a marker -- the marker, which says
    that the folder may mix two runs. Leaving the ``with`` block without committing (an error,
    Ctrl-C, SIGTERM) removes the temporaries and changes nothing.
    """

    def __init__(self, marker: str | os.PathLike[str] | None = None, marker_text: str = "") -> None:
        self.marker = None if marker is None else Path(marker)
        self.marker_text = marker_text
        self._staged: list[tuple[Path, Path]] = []  # (target, temporary)
        self._swept: set[Path] = set()

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, *exc) -> None:
        self.discard()

    def stage(self, target: str | os.PathLike[str]) -> Path:
        """A new empty temporary (mode as the target will have) to write ``target``'s content
        into by any means; renamed over ``target`` by :meth:`commit`."""
        resolved = resolve_output(target)
        if any(t == resolved for t, _ in self._staged):
            raise ValueError(f"{target} staged twice")
        resolved.parent.mkdir(parents=True, exist_ok=True)
        if resolved.parent not in self._swept:
            sweep_stale_temporaries(resolved.parent)
            self._swept.add(resolved.parent)
        with deferred_signals():
            fd, tmp = _new_temporary(resolved)
            self._staged.append((resolved, tmp))
        os.close(fd)
        return tmp

    def write_bytes(
        self, target: str | os.PathLike[str], data: bytes, desc: str | None = None
    ) -> Path:
        """Stage ``target`` with ``data`` (written and fsynced now): a bytes-like object, or
        an iterator of bytes-like pieces written in order (each written before the next is
        asked for); return the temporary. ``desc``: show a progress bar with this label
        (:mod:`easypoly.progress`; drawn only where bars are on)."""
        tmp = self.stage(target)
        with open(tmp, "wb") as handle:
            _write_pieces(handle, data, desc)
            handle.flush()
            os.fsync(handle.fileno())
        return tmp

    def write_text(self, target: str | os.PathLike[str], text: str) -> Path:
        return self.write_bytes(target, text.encode("utf-8"))

    def commit(self) -> list[Path]:
        """Make every staged file visible (see the class); return the targets."""
        staged, folders = list(self._staged), {t.parent for t, _ in self._staged}
        with deferred_signals():
            for _, tmp in staged:  # temporaries filled by other writers: flush them too
                _fsync(tmp)
            if self.marker is not None:
                atomic_write_text(self.marker, self.marker_text)
            for target, _ in staged[1:]:
                try:
                    os.unlink(target)
                except FileNotFoundError:
                    pass
            for target, tmp in staged:
                os.replace(tmp, target)
            self._staged.clear()
            for folder in folders:
                _fsync(folder, directory=True)
            if self.marker is not None:
                self.marker.unlink(missing_ok=True)
                _fsync(self.marker.parent, directory=True)
        return [t for t, _ in staged]

    def discard(self) -> None:
        """Remove the temporaries not yet committed."""
        while self._staged:
            _, tmp = self._staged.pop()
            try:
                tmp.unlink()
            except FileNotFoundError:
                pass
            except OSError as error:  # pragma: no cover - read-only after the fact
                if error.errno != errno.ENOENT:
                    raise


def _write_pieces(handle, data, desc: str | None, step: int = 16 << 20) -> None:
    """Write ``data`` (bytes-like, or an iterator of bytes-like pieces) to ``handle``, large
    pieces ``step`` bytes at a time, with a progress bar over the bytes when ``desc`` is
    given (the total is known for bytes-like data only)."""
    from easypoly import progress

    whole = not hasattr(data, "__next__")  # an iterator gives pieces
    pieces = [data] if whole else data
    total = memoryview(data).nbytes if whole else None
    with progress.bar(total=total, desc=desc or "", unit="B", unit_scale=True,
                      show=desc is not None) as bar:  # fmt: skip
        for piece in pieces:
            view = memoryview(piece).cast("B")
            for start in range(0, len(view), step):
                part = view[start : start + step]
                handle.write(part)
                bar.update(len(part))
