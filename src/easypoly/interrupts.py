"""Signals: SIGTERM / SIGHUP cleaned up like Ctrl-C, and sections that a signal must not cut.

* :func:`terminate_on_signals` (the ``easypoly`` command) turns SIGTERM and SIGHUP into a
  :class:`Terminated` exception in the main thread, so that the same ``except`` / ``finally``
  paths run as for Ctrl-C (``KeyboardInterrupt``): temporaries removed, workers stopped.
* :func:`deferred_signals` holds SIGINT / SIGTERM / SIGHUP back for the few renames that make
  a set of outputs visible (:class:`easypoly.io_utils.OutputSet`): a signal that arrives meanwhile
  takes effect once the set is complete. SIGKILL cannot be held back by anything.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: the signals easypoly cleans up after (SIGHUP: the terminal went away)
CLEANUP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


class Terminated(BaseException):
    """The process received SIGTERM or SIGHUP (a BaseException, like KeyboardInterrupt)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"terminated by {signal.Signals(signum).name}")
        self.signum = signum


def _raise_terminated(signum, frame) -> None:
    raise Terminated(signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def terminate_on_signals() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` in the main thread (a
    no-op elsewhere); the previous handlers come back afterwards."""
    if not _in_main_thread():
        yield
        return
    previous = {}
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        # an ignored signal stays ignored (``nohup`` ignores SIGHUP: the run must go on), and
        # one handled outside Python (getsignal None) is left to that handler
        if sig is not None and signal.getsignal(sig) not in (signal.SIG_IGN, None):
            previous[sig] = signal.signal(sig, _raise_terminated)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


_depth = 0
_pending: list[int] = []
_saved: dict[int, object] = {}


def _remember(signum, frame) -> None:
    if signum not in _pending:
        _pending.append(signum)


@contextmanager
def deferred_signals() -> Iterator[None]:
    """Run the block with SIGINT, SIGTERM and SIGHUP held back (main thread only; elsewhere the
    block just runs); afterwards the first signal received meanwhile is acted on as its previous
    handler would have (an exception, the default action, or nothing when ignored). Nests."""
    global _depth
    if not _in_main_thread():
        yield
        return
    if _depth == 0:
        _pending.clear()
        _saved.clear()
        for sig in CLEANUP_SIGNALS:
            if signal.getsignal(sig) is not None:  # None: installed outside Python, left alone
                _saved[sig] = signal.signal(sig, _remember)
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0:
            for sig, handler in _saved.items():
                signal.signal(sig, handler)
            if _pending:
                signum = _pending[0]
                _pending.clear()
                _redeliver(signum, _saved.get(signum))


def _redeliver(signum: int, handler) -> None:
    """Act on ``signum`` as ``handler`` (the one that was installed) would have."""
    if handler is signal.SIG_IGN:
        return
    if callable(handler):
        handler(signum, None)
        return
    # SIG_DFL (or a handler installed outside Python): let the signal take its course now
    signal.raise_signal(signum)
