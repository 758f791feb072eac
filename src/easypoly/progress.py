"""Progress bars (tqdm, on stderr) for the long steps: reading, tracking, writing, evaluating,
simulating.

Off unless switched on: library calls draw nothing. The ``easypoly`` command switches them on
(:func:`configure`) when stderr is a terminal and ``--quiet`` is not given; the environment
variable ``EASYPOLY_PROGRESS`` overrides the terminal test (``1``: always, ``0``: never).
Bars only ever write to stderr: no output file depends on them.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any

ENV_PROGRESS = "EASYPOLY_PROGRESS"

_state: dict[str, bool] = {"enabled": False}


def wanted(quiet: bool = False, stream: Any = None) -> bool:
    """Whether bars should be drawn: not ``quiet``, and ``EASYPOLY_PROGRESS`` set to 1 or, when
    it is unset (or neither 0 nor 1), ``stream`` (default stderr) is a terminal."""
    if quiet:
        return False
    forced = os.environ.get(ENV_PROGRESS, "").strip().lower()
    if forced in ("1", "true", "yes", "on"):
        return True
    if forced in ("0", "false", "no", "off"):
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def configure(enabled: bool) -> None:
    """Switch the bars on or off for this process."""
    _state["enabled"] = bool(enabled)


def enabled() -> bool:
    """Whether bars are drawn now."""
    return _state["enabled"]


@contextlib.contextmanager
def switched(on: bool) -> Iterator[None]:
    """Within the block, bars are on (``on``) or off; the previous setting comes back."""
    saved = _state["enabled"]
    _state["enabled"] = bool(on)
    try:
        yield
    finally:
        _state["enabled"] = saved


class _NoBar:
    """What :func:`bar` gives when bars are off: accepts the calls, draws nothing."""

    n = 0

    def update(self, n: float = 1) -> None:
        self.n += n

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def set_description_str(self, desc: str = "", refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def bar(
    total: float | None = None, desc: str = "", unit: str = "it", show: bool = True, **kwargs: Any
):
    """A tqdm bar on stderr (context manager with ``update(n)``), or a silent stand-in when bars
    are off (or not ``show``). Bars that finish are cleared (``leave=False``), so that the
    result lines a command prints stay as they were."""
    if not (_state["enabled"] and show):
        return _NoBar()
    from tqdm import tqdm

    kwargs.setdefault("leave", False)
    kwargs.setdefault("dynamic_ncols", True)
    kwargs.setdefault("file", sys.stderr)
    return tqdm(total=total, desc=desc, unit=unit, **kwargs)


def write(message: str) -> None:
    """Print a line on stderr above any bar (a plain print when bars are off)."""
    if _state["enabled"]:
        from tqdm import tqdm

        tqdm.write(message, file=sys.stderr)
    else:
        print(message, file=sys.stderr)
